// libFuzzer target: the virtual bus fault configuration (VirtualBusFaults::FromJson) must
// reject anything it cannot use with fw::InputError (never another exception, a crash or UB
// in the number conversions), and what it accepts must pass Check() and survive ToJson().
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/virtual_bus.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  ngarig::fw::VirtualBusFaults f;
  try {
    f = ngarig::fw::VirtualBusFaults::FromJson(text);
  } catch (const ngarig::fw::InputError&) {
    return 0;
  }
  f.Check();  // must not throw for an accepted config
  const auto again = ngarig::fw::VirtualBusFaults::FromJson(f.ToJson());
  if (!(again == f)) std::abort();
  return 0;
}
