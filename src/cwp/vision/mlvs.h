#pragma once
// Latent-space visual servoing, MLVS (the paper's eq. (aevs),
// after Felton et al.): with e = s(I) - s(I*) the latent error of the current
// frame, and L = d phi(r) / d r the interaction matrix of the latent taken at the
// desired position r* (the controller does not know r; phi's metric makes L
// nearly an isometry there),
//     v = sat_{v_max}(-gain L^+ e)   [m/s, W],
// L^+ the Moore-Penrose pseudo-inverse (32x3 -> 3x32), saturation per axis as
// PBVS. Reads only the image of the observation. Torch-free header.
#include <Eigen/Core>

#include "cwp/core/image.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/vision/encoder.h"

namespace cwp {

struct MlvsOptions {
  double gain = 0.6;   ///< [1/s], as PBVS
  double v_max = 0.5;  ///< [m/s] per axis, as PBVS
};

/// The controller factory (controllers share the encoder; each keeps no state).
/// Throws cwp::Error for an empty desired image or invalid options.
ControllerFactory MakeMlvsController(const ImageEncoder& encoder, const GrayImage& desired_image,
                                     const Eigen::Vector3d& r_star_W,
                                     const MlvsOptions& options = {});

/// L^+ of the latent at r*: (3 x d).
Eigen::MatrixXd MlvsGainMatrix(const ImageEncoder& encoder, const Eigen::Vector3d& r_star_W);

}  // namespace cwp
