#include <string>
#include <vector>

#include "ngarig/app/cli.h"
#include "ngarig/util/memory.h"

int main(int argc, char** argv) {
  ngarig::util::KeepFreedMemory();  // large buffers reused, not faulted in again (util/memory.h)
  return ngarig::app::RunCli(std::vector<std::string>(argv, argv + argc));
}
