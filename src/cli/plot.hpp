#pragma once
// `tiltdem plot DIR`: runs /usr/bin/python3 tools/tiltdem_plot.py DIR (docs/figures.md).
#include <string>
#include <vector>

namespace tiltdem {

/// The plotting script: <exe_dir>/../tools/tiltdem_plot.py, <exe_dir>/../share/tiltdem/tools/,
/// then <source dir>/tools/ (compile time); empty when none exists.
std::string find_plot_script();

/// Replaces this process by the plotting script on `args` (DIR and its options); returns only
/// on a problem, with the exit code (2: no python3, no matplotlib/numpy, no script, bad DIR).
int exec_plot(const std::vector<std::string>& args);

}  // namespace tiltdem
