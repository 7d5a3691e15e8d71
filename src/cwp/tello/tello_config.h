#pragma once
// The configuration tables (core/options_table.h) of the flight stack's options:
// the link to the drone ("tello.link"), the rc mapping ("tello.rc"), the safety
// layer ("tello.safety"), and the emulator's flight and fault settings
// ("emulator", "emulator.faults"). Ranges are the Tello SDK 2.0's physical
// bounds where it gives them.
#include "cwp/core/options_table.h"
#include "cwp/tello/emulator.h"
#include "cwp/tello/safety.h"
#include "cwp/tello/tello_link.h"
#include "cwp/tello/tello_protocol.h"

namespace cwp {

const OptionsTable<TelloLinkOptions>& TelloLinkOptionsTable();
const OptionsTable<RcMapping>& RcMappingTable();
const OptionsTable<SafetyOptions>& SafetyOptionsTable();
const OptionsTable<TelloEmulatorFaults>& TelloEmulatorFaultsTable();
/// The emulated drone's configurable part: where it sits, its video stream,
/// battery, mission pad, seed and faults (not its addresses and ports, which
/// the command line gives).
const OptionsTable<TelloEmulatorOptions>& TelloEmulatorConfigTable();

}  // namespace cwp
