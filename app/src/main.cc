#include <string>
#include <vector>

#include "ngarig/app/cli.h"

int main(int argc, char** argv) { return ngarig::app::RunCli(std::vector<std::string>(argv, argv + argc)); }
