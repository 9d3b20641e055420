#pragma once
// The simulated relay board: bytes in (the `A0 ch state checksum` framing of
// relay/relay_codec.h), relays switched on the rig. Like an LCUS-type board it
// sends nothing back; its relays keep their state when the link drops (it is
// the driver's job to open them on connect and on loss).

#include <cstddef>
#include <string_view>

#include "relay/relay_codec.h"
#include "sim/rig.h"

namespace hilstand::sim {

class RelayService {
 public:
  explicit RelayService(SimRig& rig) : rig_(rig) {}

  void feed(std::string_view bytes) {
    decoder_.feed(bytes);
    while (auto command = decoder_.next()) {
      if (rig_.command_relay(command->channel, command->closed)) {
        ++commands_;
      } else {
        ++unknown_relay_;
      }
    }
  }

  std::size_t commands() const { return commands_; }
  std::size_t unknown_relay_commands() const { return unknown_relay_; }
  std::size_t discarded_bytes() const { return decoder_.discarded_bytes(); }

 private:
  SimRig& rig_;
  relay::RelayDecoder decoder_;
  std::size_t commands_ = 0;
  std::size_t unknown_relay_ = 0;
};

}  // namespace hilstand::sim
