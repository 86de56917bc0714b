// Each subcommand registers itself on the app and returns the function that runs it.
#pragma once

#include <functional>

#include <CLI/CLI.hpp>

namespace surfront::cli {

using Runner = std::function<int()>;

Runner addInfoCommand(CLI::App& app);
Runner addDemoCommand(CLI::App& app);
Runner addFrontiersCommand(CLI::App& app);
Runner addRaycastCommand(CLI::App& app);
Runner addNbvCommand(CLI::App& app);
Runner addRenderCommand(CLI::App& app);
Runner addExploreCommand(CLI::App& app);
Runner addLiveCommand(CLI::App& app);

}  // namespace surfront::cli
