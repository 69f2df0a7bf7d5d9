#pragma once
// SIGINT/SIGTERM for the processes that run until stopped (`ngarig sim ...`, `ngarig serve`): the handlers
// for the lifetime of the object (the old ones restored after), and the signal received.
#include <csignal>

namespace ngarig::app {

inline volatile std::sig_atomic_t g_stop_signal = 0;
extern "C" inline void NgarigOnStopSignal(int sig) { g_stop_signal = sig; }

class StopSignals {
 public:
  StopSignals() {
    g_stop_signal = 0;
    struct sigaction sa {};
    sa.sa_handler = NgarigOnStopSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  int received() const { return g_stop_signal; }
  // The signal received since the last Take (0: none), cleared.
  int Take() const {
    const int sig = g_stop_signal;
    if (sig != 0) g_stop_signal = 0;
    return sig;
  }

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

}  // namespace ngarig::app
