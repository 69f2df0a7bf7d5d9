// ngarig config init | check FILE: the rig configuration of `ngarig run` and `ngarig serve`
// (app/include/ngarig/app/rig_config.h, docs/rig-config.md).
#include <iostream>

#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/rig_config.h"

namespace ngarig::app {

void RegisterConfigCommand(CLI::App& app, CommandAction& action) {
  auto* cmd = app.add_subcommand("config", "Rig configuration: `config init > rig.yaml` writes the documented default");
  cmd->require_subcommand(1);
  auto* init = cmd->add_subcommand("init", "Print the documented default rig configuration (YAML) to stdout");
  init->callback([&action] {
    action = [] {
      std::cout << DefaultRigConfigYaml();
      return kExitOk;
    };
  });
  auto file = std::make_shared<std::string>();
  auto* check = cmd->add_subcommand("check", "Check a rig configuration: unknown keys and bad values are named");
  check->add_option("FILE", *file, "the rig configuration (YAML)")->required();
  check->callback([&action, file] {
    action = [file] {
      const RigConfig c = LoadRigConfig(*file);
      std::cout << *file << ": ok (export " << c.export_target << ")\n";
      return kExitOk;
    };
  });
}

}  // namespace ngarig::app
