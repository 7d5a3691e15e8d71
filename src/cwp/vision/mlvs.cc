#include "cwp/vision/mlvs.h"

#include <Eigen/QR>

#include "cwp/core/error.h"

namespace cwp {

Eigen::MatrixXd MlvsGainMatrix(const ImageEncoder& encoder, const Eigen::Vector3d& r_star_W) {
  const Eigen::MatrixXd L = encoder.PositionJacobian(r_star_W);
  Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(L);
  CWP_THROW_IF(cod.rank() < 3, "MLVS: the latent interaction matrix at r* has rank ", cod.rank(),
               " < 3 (the position encoder is degenerate there)");
  return cod.pseudoInverse();
}

ControllerFactory MakeMlvsController(const ImageEncoder& encoder, const GrayImage& desired_image,
                                     const Eigen::Vector3d& r_star_W, const MlvsOptions& o) {
  CWP_THROW_IF(desired_image.empty(), "MLVS: empty desired image");
  CWP_THROW_IF(!(o.gain > 0) || !(o.v_max > 0), "MLVS: gain and v_max must be > 0, got ", o.gain,
               " and ", o.v_max);
  const Eigen::MatrixXd gain_matrix = MlvsGainMatrix(encoder, r_star_W);
  const Eigen::VectorXd s_star = encoder.Encode(desired_image);
  return [encoder, gain_matrix, s_star, o]() -> VelocityController {
    return [encoder, gain_matrix, s_star, o](const Observation& obs) -> Eigen::Vector3d {
      CWP_THROW_IF(obs.image.empty(), "MLVS: the observation has no image");
      const Eigen::VectorXd e = encoder.Encode(obs.image) - s_star;
      if (obs.feature) *obs.feature = e;
      const Eigen::Vector3d v = -o.gain * (gain_matrix * e);
      return v.cwiseMax(-o.v_max).cwiseMin(o.v_max);
    };
  };
}

}  // namespace cwp
