#include "ngarig/firmware_iface/socketcan_bus.h"

#include <fcntl.h>
#include <libsocketcan.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/netlink.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <spdlog/spdlog.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <thread>

#include "ngarig/firmware_iface/backoff.h"
#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {
namespace {

using std::chrono::nanoseconds;

// The error classes SocketCanBus always asks the kernel for, whatever the user's mask, so that
// bus-off tracking works; frames of classes outside the user's mask are then dropped by
// CanBus::Receive.
constexpr uint32_t kTrackedErrors = CAN_ERR_BUSOFF | CAN_ERR_RESTARTED;

static_assert(CanErrorMask::kTxTimeout == CAN_ERR_TX_TIMEOUT && CanErrorMask::kLostArbitration == CAN_ERR_LOSTARB &&
                  CanErrorMask::kController == CAN_ERR_CRTL && CanErrorMask::kProtocol == CAN_ERR_PROT &&
                  CanErrorMask::kTransceiver == CAN_ERR_TRX && CanErrorMask::kNoAck == CAN_ERR_ACK &&
                  CanErrorMask::kBusOff == CAN_ERR_BUSOFF && CanErrorMask::kBusError == CAN_ERR_BUSERROR &&
                  CanErrorMask::kRestarted == CAN_ERR_RESTARTED,
              "CanErrorMask must mirror <linux/can/error.h>");

std::string ErrnoText(int e) { return std::string(std::strerror(e)) + " (errno " + std::to_string(e) + ")"; }

std::string SetupHint(const std::string& iface) {
  return "for a real controller: `ip link set " + iface + " up type can bitrate 500000` (the drive's bitrate); "
         "for a virtual one: `modprobe vcan && ip link add dev " + iface + " type vcan && ip link set up " + iface + "`";
}

nanoseconds RealtimeNow() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return std::chrono::seconds(ts.tv_sec) + nanoseconds(ts.tv_nsec);
}

can_frame ToKernel(const CanFrame& f) {
  can_frame cf{};
  if (f.error) {
    cf.can_id = (f.id & CAN_ERR_MASK) | CAN_ERR_FLAG;
  } else if (f.extended) {
    cf.can_id = (f.id & CAN_EFF_MASK) | CAN_EFF_FLAG;
  } else {
    cf.can_id = f.id & CAN_SFF_MASK;
  }
  if (f.rtr) cf.can_id |= CAN_RTR_FLAG;
  cf.len = f.dlc;
  std::memcpy(cf.data, f.data.data(), std::min<size_t>(f.dlc, 8));
  return cf;
}

CanFrame FromKernel(const can_frame& cf) {
  CanFrame f;
  f.error = (cf.can_id & CAN_ERR_FLAG) != 0;
  f.extended = !f.error && (cf.can_id & CAN_EFF_FLAG) != 0;
  f.rtr = !f.error && (cf.can_id & CAN_RTR_FLAG) != 0;
  if (f.error)
    f.id = cf.can_id & CAN_ERR_MASK;
  else
    f.id = cf.can_id & (f.extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  f.dlc = std::min<uint8_t>(cf.len, 8);
  std::memcpy(f.data.data(), cf.data, f.dlc);
  return f;
}

}  // namespace

std::string_view ToString(CanState s) {
  switch (s) {
    case CanState::kErrorActive: return "error-active";
    case CanState::kErrorWarning: return "error-warning";
    case CanState::kErrorPassive: return "error-passive";
    case CanState::kBusOff: return "bus-off";
    case CanState::kStopped: return "stopped";
    case CanState::kSleeping: return "sleeping";
  }
  return "unknown";
}

void SocketCanOptions::Check() const {
  if (interface.empty() || interface.size() >= IFNAMSIZ)
    throw InputError("socketcan: interface must be 1.." + std::to_string(IFNAMSIZ - 1) + " characters, got '" +
                     interface + "'");
  if (std::any_of(interface.begin(), interface.end(),
                  [](char c) { return c == '/' || c == ':' || c == '\0' || std::isspace(static_cast<unsigned char>(c)); }))
    throw InputError("socketcan: interface '" + interface + "' contains '/', ':' or whitespace");
  if ((error_mask & ~CAN_ERR_MASK) != 0)
    throw InputError("socketcan: error_mask must be within CAN_ERR_MASK (0x1FFFFFFF)");
  if (send_backoff_budget < std::chrono::milliseconds{0} || send_backoff_budget > std::chrono::milliseconds{10000})
    throw InputError("socketcan: send_backoff_budget must be in 0..10000 ms, got " +
                     std::to_string(send_backoff_budget.count()) + " ms");
  if (send_backoff_initial < std::chrono::microseconds{1} ||
      (send_backoff_budget.count() > 0 && send_backoff_initial > send_backoff_budget))
    throw InputError("socketcan: send_backoff_initial must be in 1 us..send_backoff_budget, got " +
                     std::to_string(send_backoff_initial.count()) + " us");
}

SocketCanBus::SocketCanBus(Options options) : options_(std::move(options)) {
  options_.Check();
  const std::string& iface = options_.interface;
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0) {
    const int e = errno;
    if (e == EAFNOSUPPORT || e == EPROTONOSUPPORT)
      throw CanInitError("cannot open a CAN socket for " + iface + ": this kernel lacks CAN support (socket(PF_CAN, "
                         "SOCK_RAW, CAN_RAW) failed: " + ErrnoText(e) + ")",
                         "load the CAN modules (`modprobe can-raw`; `modprobe vcan` for a virtual interface) or run "
                         "the vcan tests in the VM harness: tests/vcan/run-vcan-suite <build-dir>",
                         e);
    throw CanInitError("cannot open a CAN socket for " + iface + ": " + ErrnoText(e),
                       "check the process's limits (open files) and permissions", e);
  }
  // From here on the socket must be closed on every error path.
  auto fail = [&](const std::string& what, const std::string& hint, int e) {
    ::close(fd_);
    fd_ = -1;
    throw CanInitError(what, hint, e);
  };

  const unsigned index = ::if_nametoindex(iface.c_str());
  if (index == 0) {
    const int e = errno;
    fail("no such interface: CAN interface " + iface + " does not exist (" + ErrnoText(e) + ")", SetupHint(iface), e);
  }
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, iface.c_str(), IFNAMSIZ - 1);
  if (::ioctl(fd_, SIOCGIFFLAGS, &ifr) == 0 && (ifr.ifr_flags & IFF_UP) == 0)
    fail("CAN interface " + iface + " is down", SetupHint(iface), ENETDOWN);

  const int own = options_.receive_own_messages ? 1 : 0;
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &own, sizeof own) != 0) {
    const int e = errno;
    fail("cannot set CAN_RAW_RECV_OWN_MSGS on " + iface + ": " + ErrnoText(e), "a kernel older than 2.6.25?", e);
  }
  const int on = 1;
  if (::setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMP, &on, sizeof on) != 0) {
    const int e = errno;
    fail("cannot enable SO_TIMESTAMP on " + iface + ": " + ErrnoText(e), "report this: every Linux kernel has it", e);
  }
  const int flags = ::fcntl(fd_, F_GETFL, 0);
  if (flags < 0 || ::fcntl(fd_, F_SETFL, flags | O_NONBLOCK) != 0) {
    const int e = errno;
    fail("cannot make the CAN socket on " + iface + " non-blocking: " + ErrnoText(e), "report this", e);
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(index);
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    const int e = errno;
    fail("cannot bind the CAN socket to " + iface + ": " + ErrnoText(e), SetupHint(iface), e);
  }
  // Install the defaults in the kernel (an empty filter list = every data frame).
  try {
    SetFilters({});
    SetErrorMask(options_.error_mask);
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    throw;
  }
  spdlog::debug("socketcan: opened {} (ifindex {})", iface, index);
}

SocketCanBus::~SocketCanBus() { Close(); }

void SocketCanBus::Close() {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
}

void SocketCanBus::ThrowIfClosed(const char* op) const {
  if (fd_ < 0)
    throw CanOperationError(std::string("socketcan: ") + op + " on closed bus " + options_.interface,
                            "open a new SocketCanBus", EBADF);
}

bool SocketCanBus::ApplyFilters(const std::vector<CanFilter>& filters) {
  ThrowIfClosed("SetFilters");
  std::vector<can_filter> k;
  if (filters.empty() || filters.size() > CAN_RAW_FILTER_MAX) {
    // Accept every data frame in the kernel; with too many filters CanBus::Receive filters instead.
    k.push_back(can_filter{0, 0});
  } else {
    k.reserve(filters.size());
    for (const CanFilter& f : filters) {
      // CanFilter compares the id bits under the mask and the id width; CAN_EFF_FLAG in both
      // id and mask makes the kernel compare the width. RTR is not compared (not in the mask).
      can_filter cf{};
      cf.can_id = (f.id & CAN_EFF_MASK) | (f.extended ? CAN_EFF_FLAG : 0);
      cf.can_mask = (f.mask & CAN_EFF_MASK) | CAN_EFF_FLAG;
      k.push_back(cf);
    }
  }
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, k.data(), static_cast<socklen_t>(k.size() * sizeof(can_filter))) !=
      0) {
    const int e = errno;
    throw CanOperationError("socketcan: cannot set CAN_RAW_FILTER on " + options_.interface + ": " + ErrnoText(e),
                            "too many filters? (max " + std::to_string(CAN_RAW_FILTER_MAX) + ")", e);
  }
  return !filters.empty() && filters.size() <= CAN_RAW_FILTER_MAX;
}

bool SocketCanBus::ApplyErrorMask(uint32_t mask) {
  ThrowIfClosed("SetErrorMask");
  const can_err_mask_t k = (mask & CAN_ERR_MASK) | kTrackedErrors;
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &k, sizeof k) != 0) {
    const int e = errno;
    throw CanOperationError("socketcan: cannot set CAN_RAW_ERR_FILTER on " + options_.interface + ": " + ErrnoText(e),
                            "report this", e);
  }
  // Native only when the kernel mask is exactly the user's; otherwise Receive drops the
  // tracked classes the user did not ask for.
  return (mask & kTrackedErrors) == kTrackedErrors;
}

void SocketCanBus::Send(const CanFrame& frame) {
  ThrowIfClosed("Send");
  if (frame.dlc > 8) throw InputError("socketcan: DLC " + std::to_string(frame.dlc) + " above 8");
  if (frame.error && !options_.allow_error_frame_send)
    throw InputError("socketcan: refusing to send an error frame on " + options_.interface +
                     " (set allow_error_frame_send, for tests on a vcan only)");
  if (bus_off_) {
    if (options_.bus_off_policy == BusOffPolicy::kAutoRestart)
      TryRecover();
    else
      throw CanOperationError("socketcan: bus-off on " + options_.interface + ": not sending",
                              "check wiring, termination and bitrate, then TryRecover() or `ip link set " +
                                  options_.interface + " type can restart`",
                              ENETDOWN);
  }
  const can_frame cf = ToKernel(frame);
  Backoff backoff(options_.send_backoff_initial, options_.send_backoff_budget);
  for (;;) {
    const ssize_t n = ::write(fd_, &cf, sizeof cf);
    if (n == static_cast<ssize_t>(sizeof cf)) return;
    const int e = n < 0 ? errno : EIO;
    if (e == EINTR) continue;
    if (e == ENOBUFS || e == EAGAIN) {
      if (auto d = backoff.Next()) {
        ++send_retries_;
        std::this_thread::sleep_for(*d);
        continue;
      }
      throw CanOperationError("socketcan: transmit queue of " + options_.interface + " still full after " +
                                  std::to_string(backoff.retries()) + " retries over " +
                                  std::to_string(std::chrono::duration_cast<std::chrono::milliseconds>(backoff.spent()).count()) +
                                  " ms: " + ErrnoText(e),
                              "no node acknowledges the frames? check that the drive is powered and the bus "
                              "terminated; or raise txqueuelen (`ip link set " + options_.interface +
                                  " txqueuelen 1000`) or send_backoff_budget",
                              e);
    }
    if (e == ENETDOWN)
      throw CanOperationError("socketcan: interface " + options_.interface + " is down: " + ErrnoText(e),
                              SetupHint(options_.interface), e);
    throw CanOperationError("socketcan: write to " + options_.interface + " failed: " + ErrnoText(e),
                            "check `ip -details -statistics link show " + options_.interface + "`", e);
  }
}

std::optional<CanFrame> SocketCanBus::ReceiveRaw(nanoseconds timeout, bool* filtered) {
  *filtered = false;  // CanBus::Receive knows from ApplyFilters/ApplyErrorMask what the kernel did
  ThrowIfClosed("Receive");
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    can_frame cf{};
    iovec iov{&cf, sizeof cf};
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(timeval))];
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
    if (n >= 0) {
      if (static_cast<size_t>(n) != sizeof cf)
        throw CanOperationError("socketcan: short read of " + std::to_string(n) + " bytes on " + options_.interface,
                                "CAN FD frames are not supported: leave CAN_RAW_FD_FRAMES off", EPROTO);
      CanFrame f = FromKernel(cf);
      for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMP) {
          timeval tv{};
          std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
          f.timestamp = std::chrono::seconds(tv.tv_sec) + std::chrono::microseconds(tv.tv_usec);
        }
      }
      if (f.timestamp.count() == 0) f.timestamp = RealtimeNow();
      if (f.error) {
        if (f.id & CAN_ERR_BUSOFF) {
          if (!bus_off_) spdlog::warn("socketcan: {} is bus-off", options_.interface);
          bus_off_ = true;
        }
        if (f.id & CAN_ERR_RESTARTED) bus_off_ = false;
      }
      return f;
    }
    const int e = errno;
    if (e == EINTR) continue;
    if (e != EAGAIN && e != EWOULDBLOCK) {
      if (e == ENETDOWN)
        throw CanOperationError("socketcan: interface " + options_.interface + " went down: " + ErrnoText(e),
                                SetupHint(options_.interface), e);
      throw CanOperationError("socketcan: read from " + options_.interface + " failed: " + ErrnoText(e),
                              "check `ip -details -statistics link show " + options_.interface + "`", e);
    }
    // Nothing waiting: wait for the socket until the deadline.
    const auto left = std::max(nanoseconds{0}, std::chrono::duration_cast<nanoseconds>(
                                                   deadline - std::chrono::steady_clock::now()));
    if (left.count() == 0) return std::nullopt;
    pollfd p{fd_, POLLIN, 0};
    const timespec ts{static_cast<time_t>(left.count() / 1000000000), static_cast<long>(left.count() % 1000000000)};
    const int r = ::ppoll(&p, 1, &ts, nullptr);
    if (r < 0 && errno != EINTR) {
      const int pe = errno;
      throw CanOperationError("socketcan: poll on " + options_.interface + " failed: " + ErrnoText(pe), "report this",
                              pe);
    }
    if (r == 0) return std::nullopt;
    if (p.revents & (POLLERR | POLLNVAL))
      throw CanOperationError("socketcan: socket error on " + options_.interface, "reopen the bus", EIO);
  }
}

std::optional<CanState> SocketCanBus::State() const {
  int state = 0;
  if (::can_get_state(options_.interface.c_str(), &state) != 0) return std::nullopt;
  switch (state) {
    case CAN_STATE_ERROR_ACTIVE: return CanState::kErrorActive;
    case CAN_STATE_ERROR_WARNING: return CanState::kErrorWarning;
    case CAN_STATE_ERROR_PASSIVE: return CanState::kErrorPassive;
    case CAN_STATE_BUS_OFF: return CanState::kBusOff;
    case CAN_STATE_STOPPED: return CanState::kStopped;
    case CAN_STATE_SLEEPING: return CanState::kSleeping;
    default: return std::nullopt;
  }
}

void SocketCanBus::TryRecover() {
  const std::string& iface = options_.interface;
  const std::string check = "check wiring/termination/bitrate, then `ip link set " + iface + " type can restart`";
  const auto state = State();
  if (state && (*state == CanState::kErrorActive || *state == CanState::kErrorWarning ||
                *state == CanState::kErrorPassive)) {
    bus_off_ = false;  // already restarted (restart-ms, or someone ran `ip link ... restart`)
    return;
  }
  errno = 0;
  const int r = ::can_do_restart(iface.c_str());
  const int e = errno;
  if (r != 0) {
    std::string why = e != 0 ? ErrnoText(e) : std::string("no errno");
    if (!state) why += "; the interface reports no CAN state (a vcan cannot be restarted)";
    else why += "; controller state " + std::string(ToString(*state));
    throw CanOperationError("bus-off on " + iface + ": restart failed (" + why + ")",
                            check + " (needs root or CAP_NET_ADMIN; with restart-ms set the kernel restarts by itself)",
                            e);
  }
  bus_off_ = false;
  spdlog::info("socketcan: {} restarted after bus-off", iface);
}

bool SocketCanBus::TryRestart(std::string* why) {
  if (!bus_off_.load()) return true;
  if (fd_ < 0) {
    if (why) *why = "socketcan: " + options_.interface + " is closed";
    return false;
  }
  try {
    TryRecover();
    return !bus_off_.load();
  } catch (const std::exception& e) {
    if (why) *why = e.what();
    return false;
  }
}

}  // namespace ngarig::fw
