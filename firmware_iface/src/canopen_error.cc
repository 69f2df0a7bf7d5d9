#include "ngarig/firmware_iface/canopen_error.h"

#include <fmt/format.h>

#include "ngarig/firmware_iface/sdo_client.h"

namespace ngarig::fw {

namespace sdo_abort {
const std::vector<uint32_t>& AllCodes() {
  static const std::vector<uint32_t> kAll = {
      kToggleBit,   kTimeout,        kCommandSpecifier,     kBlockSize,    kSequenceNumber,
      kCrc,         kOutOfMemory,    kUnsupportedAccess,    kWriteOnly,    kReadOnly,
      kNoObject,    kCannotMap,      kPdoLength,            kParameterIncompatible,
      kInternalIncompatible,         kHardware,             kTypeLength,   kTypeLengthHigh,
      kTypeLengthLow,                kNoSubindex,           kInvalidValue, kValueTooHigh,
      kValueTooLow, kMaxBelowMin,    kResourceNotAvailable, kGeneral,      kCannotStore,
      kLocalControl, kDeviceState,   kNoDictionary,         kNoData};
  return kAll;
}
}  // namespace sdo_abort

std::string SdoAbortText(uint32_t code) {
  using namespace sdo_abort;
  switch (code) {
    case kToggleBit: return "Toggle bit not alternated";
    case kTimeout: return "SDO protocol timed out";
    case kCommandSpecifier: return "Client/server command specifier not valid or unknown";
    case kBlockSize: return "Invalid block size (block mode only)";
    case kSequenceNumber: return "Invalid sequence number (block mode only)";
    case kCrc: return "CRC error (block mode only)";
    case kOutOfMemory: return "Out of memory";
    case kUnsupportedAccess: return "Unsupported access to an object";
    case kWriteOnly: return "Attempt to read a write only object";
    case kReadOnly: return "Attempt to write a read only object";
    case kNoObject: return "Object does not exist in the object dictionary";
    case kCannotMap: return "Object cannot be mapped to the PDO";
    case kPdoLength: return "The number and length of the objects to be mapped would exceed PDO length";
    case kParameterIncompatible: return "General parameter incompatibility reason";
    case kInternalIncompatible: return "General internal incompatibility in the device";
    case kHardware: return "Access failed due to a hardware error";
    case kTypeLength: return "Data type does not match, length of service parameter does not match";
    case kTypeLengthHigh: return "Data type does not match, length of service parameter too high";
    case kTypeLengthLow: return "Data type does not match, length of service parameter too low";
    case kNoSubindex: return "Sub-index does not exist";
    case kInvalidValue: return "Invalid value for parameter (download only)";
    case kValueTooHigh: return "Value of parameter written too high (download only)";
    case kValueTooLow: return "Value of parameter written too low (download only)";
    case kMaxBelowMin: return "Maximum value is less than minimum value";
    case kResourceNotAvailable: return "Resource not available: SDO connection";
    case kGeneral: return "General error";
    case kCannotStore: return "Data cannot be transferred or stored to the application";
    case kLocalControl:
      return "Data cannot be transferred or stored to the application because of local control";
    case kDeviceState:
      return "Data cannot be transferred or stored to the application because of the present device state";
    case kNoDictionary: return "Object dictionary dynamic generation fails or no object dictionary is present";
    case kNoData: return "No data available";
    default: return fmt::format("unknown abort code 0x{:08X}", code);
  }
}

namespace {

std::string AbortHint(uint32_t code, bool by_client) {
  if (by_client)
    return "the drive broke the SDO protocol; check that no second CANopen master (or a second node with this id) "
           "is on the bus, and the bus for errors (termination, bitrate)";
  switch (code >> 16) {
    case 0x0503:
    case 0x0504: return "SDO protocol problem; check for a second master on the bus and for bus errors";
    case 0x0601: return "the object's access type forbids this; check the drive's object dictionary (EDS)";
    case 0x0602:
    case 0x0609:
      if ((code & 0xFFF0) == 0x0030)
        return "the value is outside the drive's range; check the turntable options (velocity, acceleration, "
               "window) against the drive's manual";
      return "the drive does not have this object; is it a CiA 402 drive, and is the node id right?";
    case 0x0604: return "the drive refuses this PDO mapping; ngarig falls back to SDO-only mode";
    case 0x0606: return "the drive reports a hardware error; check its display/LEDs and its manual";
    case 0x0607: return "the object's size differs from what ngarig expects; check the drive's object dictionary";
    case 0x060A: return "the drive's SDO server is busy; retry after a moment";
    case 0x0800:
      if (code == sdo_abort::kLocalControl)
        return "the drive is under local control; switch it to remote (CAN) control";
      if (code == sdo_abort::kDeviceState)
        return "the drive refuses this in its present state; disable it (or put it in pre-operational) first";
      return "see the drive's manual for this abort";
    default: return "see the drive's manual for this abort code";
  }
}

}  // namespace

SdoAbortError::SdoAbortError(uint8_t node, uint16_t index, uint8_t subindex, uint32_t code, bool by_client)
    : HardwareError(fmt::format("node {}, object 0x{:04X}:{:02X}: SDO transfer aborted by {} with 0x{:08X} ({})",
                                node, index, subindex, by_client ? "the master" : "the drive", code,
                                SdoAbortText(code)),
                    AbortHint(code, by_client)),
      node_(node),
      index_(index),
      subindex_(subindex),
      code_(code),
      by_client_(by_client),
      text_(SdoAbortText(code)) {}

SdoTimeoutError::SdoTimeoutError(uint8_t node, uint16_t index, uint8_t subindex, bool download, int64_t timeout_ms,
                                 int attempts)
    : CanTimeoutError(fmt::format("node {}, object 0x{:04X}:{:02X}: no SDO response to the {} within {} ms{} "
                                  "(the master sent abort 0x05040000){}",
                                  node, index, subindex, download ? "write" : "read", timeout_ms,
                                  attempts > 1 ? fmt::format(", {} attempts", attempts) : std::string(),
                                  download ? "; whether the write took effect is unknown" : ""),
                      "check that the drive is powered, its node id and bitrate, the bus wiring and termination; "
                      "a slow drive may need a longer SDO timeout (--sdo-timeout-ms)"),
      index_(index),
      subindex_(subindex),
      download_(download) {}

}  // namespace ngarig::fw
