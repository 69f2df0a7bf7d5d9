#include "ngarig/app/appliance.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "ngarig/acquisition/errors.h"

namespace ngarig::app {

using fw::gripper::RigStage;
using fw::gripper::RigState;
using fw::gripper::RigStatus;

void ApplianceOptions::Check() const {
  if (node < 1 || node > fw::gripper::kMaxNode)
    throw acq::InputError(fmt::format("serve: node {} is outside 1..{}", node, fw::gripper::kMaxNode));
  if (status_period < std::chrono::milliseconds(10) || status_period > std::chrono::milliseconds(60000))
    throw acq::InputError(fmt::format("serve: status period {} ms is outside 10..60000 ms", status_period.count()));
}

Appliance::Appliance(fw::CanBus& bus, const fw::Clock& clock, RunFn run, std::function<void()> abort,
                     ApplianceOptions options)
    : bus_(bus), clock_(clock), run_(std::move(run)), abort_(std::move(abort)), options_(options) {
  options_.Check();
}

Appliance::~Appliance() { Join(); }

void Appliance::Join() {
  if (worker_.joinable()) worker_.join();
}

RigStatus Appliance::status() const {
  std::lock_guard lk(mu_);
  return status_;
}

void Appliance::Set(const RigStatus& s) {
  std::lock_guard lk(mu_);
  if (s.state != status_.state || s.stage != status_.stage || s.progress_percent != status_.progress_percent ||
      s.error_code != status_.error_code || s.axes != status_.axes) {
    status_ = s;
    dirty_ = true;
  }
}

void Appliance::Send(std::chrono::nanoseconds now) {
  RigStatus s;
  {
    std::lock_guard lk(mu_);
    const bool due = !last_sent_ || now - *last_sent_ >= options_.status_period;
    if (!dirty_ && !due) return;
    dirty_ = false;
    s = status_;
  }
  s.counter = counter_++;
  last_sent_ = now;
  try {
    bus_.Send(fw::gripper::Encode(s, options_.node));
  } catch (const std::exception& e) {
    spdlog::warn("serve: the status frame could not be sent: {}", e.what());
  }
}

void Appliance::Poll() {
  const auto now = clock_.Now();
  while (auto f = bus_.Receive(std::chrono::nanoseconds(0))) {
    fw::gripper::PanelStart press;
    const auto v = fw::gripper::Decode(*f, options_.node, &press);
    if (v == fw::gripper::Verdict::kOtherId) continue;
    if (v != fw::gripper::Verdict::kOk) {
      spdlog::warn("serve: a PanelStart frame was rejected ({})", fw::gripper::ToString(v));
      continue;
    }
    if (last_press_ && *last_press_ == press.counter) continue;  // the same press, repeated
    last_press_ = press.counter;
    if (press.command == fw::gripper::StartCommand::kAbort) {
      if (busy_.load()) {
        spdlog::warn("serve: abort pressed: stopping the run");
        if (abort_) abort_();
      }
      continue;
    }
    if (busy_.load()) {
      spdlog::info("serve: start pressed while a run is in progress: ignored");
      continue;
    }
    Join();  // the previous worker has finished (busy_ is false)
    const int index = ++runs_;
    busy_.store(true);
    Set({0, RigState::kBusy, RigStage::kScan, 0, 0, 0});
    spdlog::info("serve: start pressed (button {}): run {}", press.button, index);
    worker_ = std::thread([this, index] {
      RunOutcome out;
      try {
        out = run_(index, [this](RigStage stage, int percent) { Set({0, RigState::kBusy, stage, percent, 0, 0}); });
      } catch (const std::exception& e) {
        spdlog::error("serve: run {} failed: {}", index, e.what());
        out.exit_code = 1;
      }
      if (out.exit_code == 0) {
        Set({0, RigState::kDone, RigStage::kNone, 100, 0, std::min(out.axes, 255)});
      } else {
        failed_.fetch_add(1);
        Set({0, RigState::kError, RigStage::kNone, 0, static_cast<uint16_t>(out.exit_code * 256), 0});
      }
      busy_.store(false);
    });
  }
  Send(now);
}

}  // namespace ngarig::app
