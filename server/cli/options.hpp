#pragma once
/// The options several subcommands share, declared once: their names, checks and the common
/// part of their help. A command's own wording (what its --json prints, what its traces are)
/// is the help argument.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace epsqc::cli {

/// Most worker threads a command may ask for; 0 means one per core.
inline constexpr int kMaxThreads = 256;

/// --profile FILE, required.
inline CLI::Option* AddProfileOption(CLI::App* cmd, std::string& profile) {
  return cmd
      ->add_option("--profile", profile, "profile JSON file (e.g. profiles/sp-eps-paper.json)")
      ->required();
}

/// --measured FILE, required: one trace, or (a vector) repeatable.
inline CLI::Option* AddMeasuredOption(CLI::App* cmd, std::string& measured,
                                      const std::string& help) {
  return cmd->add_option("--measured", measured, help)->required();
}
inline CLI::Option* AddMeasuredOption(CLI::App* cmd, std::vector<std::string>& measured,
                                      const std::string& help) {
  return cmd->add_option("--measured", measured, help + "; repeatable")->required();
}

/// --json: print one JSON object instead of text.
inline CLI::Option* AddJsonFlag(CLI::App* cmd, bool& json, const std::string& help) {
  return cmd->add_flag("--json", json, help);
}

/// --threads N, 0 (the default) for one per core.
inline CLI::Option* AddThreadsOption(CLI::App* cmd, int& threads, const std::string& what) {
  return cmd->add_option("--threads", threads, what + " (default 0: one per core)")
      ->check(CLI::Range(0, kMaxThreads));
}

}  // namespace epsqc::cli
