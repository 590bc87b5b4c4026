// tiltdem command-line entry point (subcommands are added in src/cli/).
#include <cstdio>

int main() {
  std::puts("tiltdem: under construction");
  return 0;
}
