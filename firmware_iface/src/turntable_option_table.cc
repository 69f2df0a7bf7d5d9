#include "ngarig/firmware_iface/turntable_option_table.h"

namespace ngarig::fw {
namespace {

using util::Field;
using T = TurntableOptions;

std::vector<TurntableOptionField> MakeFields() {
  return {
      util::IntegerOption<T>("node_id", Field(&T::node_id), "", "CANopen node id of the drive, 1..127"),
      util::IntegerOption<T>("motor_counts_per_rev", Field(&T::motor_counts_per_rev), "counts",
                             "encoder counts per motor revolution, 1..16777216"),
      util::NumberOption<T>("gear_ratio", Field(&T::gear_ratio), "", "motor revolutions per turntable revolution, (0, 10000]"),
      util::NumberOption<T>("profile_velocity_deg_s", Field(&T::profile_velocity_deg_s), "deg/s",
                            "turntable profile velocity (0x6081), (0, 3600]"),
      util::NumberOption<T>("profile_acceleration_deg_s2", Field(&T::profile_acceleration_deg_s2), "deg/s2",
                            "profile acceleration (0x6083), (0, 36000]"),
      util::NumberOption<T>("profile_deceleration_deg_s2", Field(&T::profile_deceleration_deg_s2), "deg/s2",
                            "profile deceleration (0x6084), (0, 36000]"),
      util::NumberOption<T>("position_window_deg", Field(&T::position_window_deg), "deg",
                            "\"target reached\" = within this for window_time_ms (0x6067), (0, 10]"),
      util::IntegerOption<T>("window_time_ms", Field(&T::window_time_ms), "ms", "position window time (0x6068), 0..65535"),
      util::MillisecondsOption<T>("settle_timeout_ms", Field(&T::settle_timeout),
                                  "set-point acknowledged -> target reached, 1..600000"),
      util::IntegerOption<T>("homing_method", Field(&T::homing_method), "",
                             "CiA 402 homing method (0x6098; 37/35: the current position is home)"),
      util::MillisecondsOption<T>("homing_timeout_ms", Field(&T::homing_timeout), "homing start -> attained, 1..600000"),
      util::IntegerOption<T>("homing_fallback_method", Field(&T::homing_fallback_method), "",
                             "tried when the drive refuses homing_method; 0 = none"),
      util::MillisecondsOption<T>("heartbeat_period_ms", Field(&T::heartbeat_period),
                                  "the drive's heartbeat, written to its 0x1017, 1..65535"),
      util::NumberOption<T>("heartbeat_consumer_factor", Field(&T::heartbeat_consumer_factor), "",
                            "ngarig gives up on the drive after factor x period + margin, [1.1, 20]"),
      util::MillisecondsOption<T>("heartbeat_consumer_margin_ms", Field(&T::heartbeat_consumer_margin),
                                  "added to factor x period (350 ms in all by default), 0..10000"),
      util::MillisecondsOption<T>("sdo_timeout_ms", Field(&T::sdo_timeout), "per SDO response, 1..60000"),
      util::IntegerOption<T>("sdo_retries", Field(&T::sdo_retries), "", "attempts after a timed-out SDO request, 0..10"),
      util::MillisecondsOption<T>("boot_timeout_ms", Field(&T::boot_timeout),
                                  "the drive's first life sign (boot-up or heartbeat), 1..600000"),
      util::MillisecondsOption<T>("state_timeout_ms", Field(&T::state_timeout),
                                  "per CiA 402 state transition (and the quick stop's way to standstill), 1..60000"),
      util::MillisecondsOption<T>("stop_timeout_ms", Field(&T::stop_timeout),
                                  "the whole halt sequence (quick stop, disable voltage), bus-off included, 1..60000"),
      util::BoolOption<T>("reset_communication_on_connect", Field(&T::reset_communication_on_connect),
                          "NMT reset communication first, then wait for the boot-up"),
      util::IntegerOption<T>("max_fault_resets", Field(&T::max_fault_resets), "",
                             "fault resets tried when the drive is in Fault at connect, 0..10"),
      util::BoolOption<T>("use_pdo", Field(&T::use_pdo), "false: SDO only (set-points by SDO, status polled)"),
      util::BoolOption<T>("use_drive_pdo_mapping", Field(&T::use_drive_pdo_mapping),
                          "true: the drive's own RPDO1/TPDO1, for drives whose PDOs cannot be remapped"),
      util::MillisecondsOption<T>("sdo_poll_period_ms", Field(&T::sdo_poll_period), "SDO-only mode: status poll period, 0..1000"),
      util::MillisecondsOption<T>("pdo_resend_period_ms", Field(&T::pdo_resend_period),
                                  "PDO mode: RPDO1 sent again while a set-point waits for its answer; 0 = never, 0..10000"),
      util::IntegerOption<T>("master_node_id", Field(&T::master_node_id), "",
                             "ngarig's own heartbeat is 0x700 + this id, 1..127, not node_id"),
      util::MillisecondsOption<T>("master_heartbeat_period_ms", Field(&T::master_heartbeat_period),
                                  "ngarig's heartbeat; 0 = none (and the drive does not supervise ngarig), else 1..65535"),
      util::BoolOption<T>("drive_supervision", Field(&T::drive_supervision),
                          "configure the drive's heartbeat consumer (0x1016) and 0x6007; restored on exit"),
      util::NumberOption<T>("drive_consumer_factor", Field(&T::drive_consumer_factor), "",
                            "the drive stops the motor within factor x master period of losing ngarig, [1.1, 10]"),
      util::IntegerOption<T>("abort_connection_option", Field(&T::abort_connection_option), "",
                             "0x6007: 0 none, 1 fault, 2 disable voltage, 3 quick stop"),
  };
}

}  // namespace

const std::vector<TurntableOptionField>& TurntableOptionFields() {
  static const std::vector<TurntableOptionField> fields = MakeFields();
  return fields;
}

}  // namespace ngarig::fw
