#pragma once
// The latent-space view of a flight dataset and the image-feedback controller of
// the paper's section 4 (issue 5): the state the D-learning controller sees is
// e = s(I) - s(I*), the difference of the image encoder's codes of the current
// and the desired frame; its action is the velocity command u [m/s, W].
#include <Eigen/Core>

#include "cwp/core/dataset.h"
#include "cwp/core/image.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/vision/encoder.h"

namespace cwp {

/// One trajectory per flight: t_i, x_i = psi(I_i) - s_star (latent_dim), u_i =
/// v_cmd_i (3). Frames with index % stride != 0 are skipped (stride >= 1).
/// Throws cwp::Error if the data has no images or s_star has the wrong size.
Dataset BuildLatentDataset(const ImageEncoder& encoder, const FlightDataset& data,
                           const Eigen::VectorXd& s_star, int stride = 1);

/// The latent trajectories a latent controller recorded in an evaluation
/// (Observation::feature, stored every trajectory_stride steps): t, x = e,
/// u = v_cmd per recorded step, one trajectory per run ("<set><index>"); runs with
/// fewer than 2 recorded samples are left out. With the converged fraction and
/// the median time to converge of the runs: a FlightBatch for online D-learning.
/// Throws cwp::Error if a recorded feature is not latent_dim long.
FlightBatch FlightBatchFromEvaluation(const EvaluationSummary& s, int latent_dim);

/// u = c(psi(I) - s*): a latent-space policy closed through the camera. Reads only
/// the observation's image. Throws on a policy whose state dimension is not the
/// encoder's latent dimension, or an observation without an image.
ControllerFactory MakeLatentPolicyController(const ImageEncoder& encoder, const Policy& policy,
                                             const Eigen::VectorXd& s_star);

}  // namespace cwp
