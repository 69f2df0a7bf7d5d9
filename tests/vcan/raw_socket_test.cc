// vcan/RawSocket.*: CAN_RAW sockets on a real SocketCAN interface (a vcan), kernel API only.
//
// The interface is named by NGARIG_VCAN_IFACE (default vcan0). tests/vcan/run-vcan-suite
// creates it (natively, or inside a QEMU VM when this kernel has no CAN support) and runs
// these tests with `ctest -L vcan`; run directly on a machine without the interface they
// GTEST_SKIP loudly (ctest reports them as skipped, never as passed).
#include <gtest/gtest.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <string>
#include <utility>

namespace {

constexpr canid_t kAcceptedId = 0x123;
constexpr canid_t kRejectedId = 0x321;
constexpr can_err_mask_t kErrorMask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_ACK | CAN_ERR_RESTARTED;
// A frame that must not arrive is waited for this long; one that must arrive, much longer
// (the suite may run under software emulation).
constexpr int kAbsentTimeoutMs = 100;
constexpr int kPresentTimeoutMs = 5000;

std::string IfaceName() {
  const char* env = std::getenv("NGARIG_VCAN_IFACE");
  return (env != nullptr && *env != '\0') ? std::string(env) : std::string("vcan0");
}

std::string Errno() { return std::string(std::strerror(errno)) + " (errno " + std::to_string(errno) + ")"; }

std::string SkipBanner(const std::string& why) {
  return "\n"
         "########################################################################\n"
         "##  vcan TEST SKIPPED, NOT PASSED: " + why + "\n"
         "##  Run the vcan suite through the harness, which provides the interface:\n"
         "##      tests/vcan/run-vcan-suite <build-dir>\n"
         "########################################################################";
}

// An owned file descriptor.
class Fd {
 public:
  Fd() = default;
  explicit Fd(int fd) : fd_(fd) {}
  Fd(Fd&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}
  Fd& operator=(Fd&& other) noexcept {
    if (this != &other) {
      Reset();
      fd_ = std::exchange(other.fd_, -1);
    }
    return *this;
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() { Reset(); }
  int get() const { return fd_; }
  bool valid() const { return fd_ >= 0; }

 private:
  void Reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  int fd_ = -1;
};

can_frame MakeFrame(canid_t id, std::initializer_list<uint8_t> payload) {
  can_frame f{};
  f.can_id = id;
  f.len = static_cast<uint8_t>(payload.size());
  size_t i = 0;
  for (uint8_t b : payload) f.data[i++] = b;
  return f;
}

// Poll `fd` for input for up to `timeout_ms`: 1 readable, 0 timed out, -1 error.
int WaitReadable(int fd, int timeout_ms) {
  pollfd p{fd, POLLIN, 0};
  int r;
  do {
    r = ::poll(&p, 1, timeout_ms);
  } while (r < 0 && errno == EINTR);
  return r < 0 ? -1 : (r > 0 && (p.revents & POLLIN) ? 1 : 0);
}

struct Received {
  can_frame frame{};
  sockaddr_can from{};
  std::optional<timeval> timestamp;
  bool control_truncated = false;
};

class RawSocketTest : public ::testing::Test {
 protected:
  void SetUp() override {
    iface_ = IfaceName();
    ASSERT_LT(iface_.size(), static_cast<size_t>(IFNAMSIZ)) << "NGARIG_VCAN_IFACE too long: " << iface_;
    Fd probe(::socket(PF_CAN, SOCK_RAW, CAN_RAW));
    if (!probe.valid()) {
      GTEST_SKIP() << SkipBanner("this kernel has no AF_CAN/CAN_RAW support: socket() failed: " + Errno());
    }
    ifreq ifr{};
    std::memcpy(ifr.ifr_name, iface_.c_str(), iface_.size() + 1);
    if (::ioctl(probe.get(), SIOCGIFINDEX, &ifr) < 0) {
      GTEST_SKIP() << SkipBanner("CAN interface '" + iface_ + "' does not exist: SIOCGIFINDEX: " + Errno());
    }
    ifindex_ = ifr.ifr_ifindex;
    ASSERT_EQ(::ioctl(probe.get(), SIOCGIFFLAGS, &ifr), 0) << "SIOCGIFFLAGS " << iface_ << ": " << Errno();
    ASSERT_TRUE(ifr.ifr_flags & IFF_UP) << "CAN interface '" << iface_ << "' exists but is down (ip link set up "
                                        << iface_ << ")";
  }

  // A CAN_RAW socket bound to the interface (invalid, with a test failure, on error).
  Fd OpenBound() {
    Fd s(::socket(PF_CAN, SOCK_RAW, CAN_RAW));
    if (!s.valid()) {
      ADD_FAILURE() << "socket(PF_CAN, SOCK_RAW, CAN_RAW): " << Errno();
      return s;
    }
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifindex_;
    if (::bind(s.get(), reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      ADD_FAILURE() << "bind to " << iface_ << ": " << Errno();
      return Fd();
    }
    return s;
  }

  // Socket A of the tests: accepts only standard id 0x123, the given error classes, and
  // timestamps what it receives.
  Fd OpenFilteredReceiver() {
    Fd s = OpenBound();
    if (!s.valid()) return s;
    can_filter filter{kAcceptedId, CAN_SFF_MASK};
    if (::setsockopt(s.get(), SOL_CAN_RAW, CAN_RAW_FILTER, &filter, sizeof filter) != 0) {
      ADD_FAILURE() << "setsockopt(CAN_RAW_FILTER): " << Errno();
      return Fd();
    }
    can_err_mask_t err_mask = kErrorMask;
    if (::setsockopt(s.get(), SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) != 0) {
      ADD_FAILURE() << "setsockopt(CAN_RAW_ERR_FILTER): " << Errno();
      return Fd();
    }
    int on = 1;
    if (::setsockopt(s.get(), SOL_SOCKET, SO_TIMESTAMP, &on, sizeof on) != 0) {
      ADD_FAILURE() << "setsockopt(SO_TIMESTAMP): " << Errno();
      return Fd();
    }
    return s;
  }

  static void Send(const Fd& s, const can_frame& f) {
    ssize_t n = ::write(s.get(), &f, sizeof f);
    ASSERT_EQ(n, static_cast<ssize_t>(sizeof f)) << "write CAN frame id 0x" << std::hex << f.can_id << ": "
                                                 << Errno();
  }

  static std::optional<Received> Receive(const Fd& s) {
    Received r;
    iovec iov{&r.frame, sizeof r.frame};
    alignas(cmsghdr) std::array<char, CMSG_SPACE(sizeof(timeval)) + 64> control{};
    msghdr msg{};
    msg.msg_name = &r.from;
    msg.msg_namelen = sizeof r.from;
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control.data();
    msg.msg_controllen = control.size();
    ssize_t n = ::recvmsg(s.get(), &msg, MSG_DONTWAIT);
    if (n != static_cast<ssize_t>(sizeof(can_frame))) {
      ADD_FAILURE() << "recvmsg returned " << n << " (want " << sizeof(can_frame) << "): " << Errno();
      return std::nullopt;
    }
    r.control_truncated = (msg.msg_flags & MSG_CTRUNC) != 0;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMP && c->cmsg_len >= CMSG_LEN(sizeof(timeval))) {
        timeval tv{};
        std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
        r.timestamp = tv;
      }
    }
    return r;
  }

  std::string iface_;
  int ifindex_ = 0;
};

double Seconds(const timeval& tv) { return static_cast<double>(tv.tv_sec) + static_cast<double>(tv.tv_usec) * 1e-6; }

timeval Now() {
  timeval tv{};
  ::gettimeofday(&tv, nullptr);
  return tv;
}

TEST_F(RawSocketTest, GetsockoptReturnsTheFilterAndErrorMaskSet) {
  Fd a = OpenFilteredReceiver();
  ASSERT_TRUE(a.valid());

  std::array<can_filter, 4> filters{};
  socklen_t len = sizeof filters;
  ASSERT_EQ(::getsockopt(a.get(), SOL_CAN_RAW, CAN_RAW_FILTER, filters.data(), &len), 0)
      << "getsockopt(CAN_RAW_FILTER): " << Errno();
  ASSERT_EQ(len, sizeof(can_filter)) << "expected exactly one filter back";
  EXPECT_EQ(filters[0].can_id, kAcceptedId);
  EXPECT_EQ(filters[0].can_mask, static_cast<canid_t>(CAN_SFF_MASK));

  can_err_mask_t err_mask = 0;
  len = sizeof err_mask;
  ASSERT_EQ(::getsockopt(a.get(), SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, &len), 0)
      << "getsockopt(CAN_RAW_ERR_FILTER): " << Errno();
  ASSERT_EQ(len, sizeof err_mask);
  EXPECT_EQ(err_mask, kErrorMask);

  int on = 0;
  len = sizeof on;
  ASSERT_EQ(::getsockopt(a.get(), SOL_SOCKET, SO_TIMESTAMP, &on, &len), 0) << "getsockopt(SO_TIMESTAMP): " << Errno();
  EXPECT_NE(on, 0);
}

TEST_F(RawSocketTest, FrameWithOtherIdIsFilteredOut) {
  Fd a = OpenFilteredReceiver();
  Fd b = OpenBound();
  ASSERT_TRUE(a.valid());
  ASSERT_TRUE(b.valid());

  ASSERT_NO_FATAL_FAILURE(Send(b, MakeFrame(kRejectedId, {0xAA, 0x55})));
  EXPECT_EQ(WaitReadable(a.get(), kAbsentTimeoutMs), 0)
      << "socket A (filter 0x123/0x7FF) received a frame although only id 0x321 was sent";
}

TEST_F(RawSocketTest, MatchingFrameArrivesByteExactWithTimestamp) {
  Fd a = OpenFilteredReceiver();
  Fd b = OpenBound();
  ASSERT_TRUE(a.valid());
  ASSERT_TRUE(b.valid());

  const can_frame sent = MakeFrame(kAcceptedId, {0xDE, 0xAD, 0xBE, 0xEF, 0x00, 0x7F, 0x80, 0xFF});
  const timeval before = Now();
  // The rejected frame goes first: if the filter let it through, it would be read first.
  ASSERT_NO_FATAL_FAILURE(Send(b, MakeFrame(kRejectedId, {0x01})));
  ASSERT_NO_FATAL_FAILURE(Send(b, sent));

  ASSERT_EQ(WaitReadable(a.get(), kPresentTimeoutMs), 1)
      << "socket A received nothing within " << kPresentTimeoutMs << " ms after id 0x123 was sent";
  std::optional<Received> got = Receive(a);
  const timeval after = Now();
  ASSERT_TRUE(got.has_value());

  EXPECT_EQ(got->frame.can_id, kAcceptedId) << std::hex << "got id 0x" << got->frame.can_id;
  ASSERT_EQ(got->frame.len, sent.len);
  for (int i = 0; i < sent.len; ++i) {
    EXPECT_EQ(got->frame.data[i], sent.data[i]) << "payload byte " << i;
  }
  EXPECT_EQ(std::memcmp(got->frame.data, sent.data, sent.len), 0);
  EXPECT_EQ(got->from.can_family, AF_CAN);
  EXPECT_EQ(got->from.can_ifindex, ifindex_);

  EXPECT_FALSE(got->control_truncated) << "control data truncated (MSG_CTRUNC)";
  ASSERT_TRUE(got->timestamp.has_value()) << "no SCM_TIMESTAMP control message although SO_TIMESTAMP is on";
  const double ts = Seconds(*got->timestamp);
  EXPECT_GT(ts, 0.0);
  EXPECT_GE(ts, Seconds(before) - 1.0) << "timestamp before the frame was sent";
  EXPECT_LE(ts, Seconds(after) + 1.0) << "timestamp after the frame was received";

  EXPECT_EQ(WaitReadable(a.get(), kAbsentTimeoutMs), 0) << "socket A received a second frame (only one matched)";
}

TEST_F(RawSocketTest, SenderDoesNotReceiveItsOwnFrames) {
  Fd b = OpenBound();  // no filter: B would accept any frame, but CAN_RAW_RECV_OWN_MSGS is off
  Fd c = OpenBound();  // a third socket without a filter sees it (local loopback is on)
  ASSERT_TRUE(b.valid());
  ASSERT_TRUE(c.valid());

  const can_frame sent = MakeFrame(kRejectedId, {0x11, 0x22, 0x33});
  ASSERT_NO_FATAL_FAILURE(Send(b, sent));
  ASSERT_EQ(WaitReadable(c.get(), kPresentTimeoutMs), 1) << "the unfiltered socket did not see the frame";
  std::optional<Received> got = Receive(c);
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->frame.can_id, kRejectedId);
  ASSERT_EQ(got->frame.len, sent.len);
  EXPECT_EQ(std::memcmp(got->frame.data, sent.data, sent.len), 0);
  EXPECT_EQ(WaitReadable(b.get(), kAbsentTimeoutMs), 0) << "the sender received its own frame";
}

}  // namespace
