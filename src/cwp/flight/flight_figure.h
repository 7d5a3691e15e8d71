#pragma once
// The figure of a real flight (`cwp fly`, `cwp collect-real`): position, the
// commands sent, the controller's distance to the goal and the safety actions
// against the flight clock, from the recorded HDF5 file.
#include <filesystem>

#include "cwp/flightdata/flight_dataset.h"

namespace cwp {

/// Writes the PNG; throws cwp::Error when `data` lacks the real-flight columns.
void WriteFlightFigure(const std::filesystem::path& png, const FlightDataset& data,
                       const std::string& title);

}  // namespace cwp
