// surfront: surface frontier exploration engine, command line.
#include <cstdio>
#include <exception>
#include <map>
#include <string>

#include <CLI/CLI.hpp>

#include "cli_common.h"
#include "commands.h"
#include <surfront/core/error.h>

int main(int argc, char** argv) {
  using namespace surfront;
  CLI::App app{
      "surfront: surface frontiers for autonomous 3D exploration (Senarathne & Wang, SSRR 2016).\n"
      "Reads OctoMap maps (.bt, .ot), detects surface frontiers, ranks next-best views.\n"
      "Run 'surfront <command> --help' for a command's options."};
  app.require_subcommand(1);
  app.set_version_flag("--version", "surfront 0.1.0");
  std::map<CLI::App*, cli::Runner> runners;
  auto add = [&](cli::Runner r) { runners[app.get_subcommands({}).back()] = std::move(r); };
  add(cli::addInfoCommand(app));
  add(cli::addDemoCommand(app));
  add(cli::addFrontiersCommand(app));
  add(cli::addRaycastCommand(app));
  add(cli::addNbvCommand(app));
  add(cli::addRenderCommand(app));
  add(cli::addExploreCommand(app));
  add(cli::addLiveCommand(app));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "surfront: %s (see --help)\n", e.what());
    return cli::kExitUsage;
  }
  try {
    for (auto& [sub, run] : runners) {
      if (sub->parsed()) return run();
    }
    return cli::kExitUsage;
  } catch (const LimitError& e) {
    std::fprintf(stderr, "surfront: %s\n", e.what());
    return cli::kExitLimit;
  } catch (const ParameterError& e) {
    std::fprintf(stderr, "surfront: %s\n", e.what());
    return cli::kExitUsage;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "surfront: %s\n", e.what());
    return cli::kExitError;
  }
}
