// hilstand-guard: the guardian `hilstand run` starts beside itself for each
// stand with a parasitic load (drivers/guard/guardian.h). Thin: the logic is
// in drivers/guard. Not meant to be started by hand.

#include <unistd.h>

#include <CLI/CLI.hpp>

#include "guard/guardian.h"

int main(int argc, char** argv) {
  hilstand::guard::GuardianConfig c;
  CLI::App app("The guardian of a hilstand run: opens every relay (switches the electronic load's input off) when "
               "the controller that started it dies without saying the run ended safely");
  app.add_option("--relay", c.relay_uri, "The relay board's URI");
  app.add_flag("--relay-proxy", c.relay_proxy,
               "The board takes one client: be it, and offer the controller a pseudo-terminal in its place");
  app.add_option("--channel", c.relay_channels, "A relay of the bank (repeat)");
  app.add_option("--ohm", c.relay_ohms, "Its resistor in ohm (repeat, in the order of --channel)");
  app.add_option("--eload", c.eload_uri, "The electronic load's URI");
  app.add_option("--eload-min", c.eload_min_ohm, "Its smallest resistance (ohm)");
  app.add_option("--eload-max", c.eload_max_ohm, "Its largest resistance (ohm)");
  app.add_option("--cycler", c.cycler_uri, "The cycler's MacNet URI (for --stop-cycler)");
  app.add_option("--chan", c.cycler_chan, "The cycler channel, MacNet Chan (0-based)");
  app.add_flag("--stop-cycler", c.stop_cycler, "Also suspend the cycler channel when the controller is lost");
  app.add_option("--record", c.record_path, "The record file to write when acting")->required();
  app.add_option("--stand", c.stand, "The stand, as the record names it");
  app.add_option("--run", c.run_id, "The run's id, if known (the controller may also send it)");
  CLI11_PARSE(app, argc, argv);
  return hilstand::guard::run_guardian(std::move(c), STDIN_FILENO, STDOUT_FILENO);
}
