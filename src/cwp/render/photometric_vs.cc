#include "cwp/render/photometric_vs.h"

#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpImage.h>
#include <visp3/core/vpMatrix.h>
#include <visp3/visual_features/vpFeatureLuminance.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "cwp/core/error.h"
#include "cwp/render/perturbation.h"

namespace cwp {
namespace {

// ViSP's derivativeFilterX/Y reach 3 px from the centre pixel.
constexpr int kGradientReachPx = 3;

// vpFeatureLuminance with a configurable border: `bord` is protected and fixed
// at 10 by the constructor; init(h, w, Z) sizes the feature from it, so it is
// set before init.
class Luminance : public vpFeatureLuminance {
 public:
  Luminance(int border, const CameraIntrinsics& k, double depth_m) {
    bord = static_cast<unsigned int>(border);
    init(static_cast<unsigned int>(k.height), static_cast<unsigned int>(k.width), depth_m);
    vpCameraParameters cam(k.fx, k.fy, k.cx, k.cy);
    setCameraParameters(cam);
  }
};

vpImage<unsigned char> ToVisp(const GrayImage& g) {
  vpImage<unsigned char> I(static_cast<unsigned int>(g.height), static_cast<unsigned int>(g.width));
  std::copy(g.pixels.begin(), g.pixels.end(), I.bitmap);
  return I;
}

struct Shared {
  CameraIntrinsics intrinsics;
  CameraMount mount;
  PhotometricVsOptions options;
  int border = 0;
  std::shared_ptr<Luminance> desired;
};

void CheckSize(const GrayImage& g, const CameraIntrinsics& k, const char* what) {
  if (g.width != k.width || g.height != k.height ||
      g.pixels.size() != static_cast<size_t>(k.width) * k.height)
    throw Error(std::string("MakePhotometricVsController: ") + what + " is " +
                std::to_string(g.width) + "x" + std::to_string(g.height) + ", intrinsics are " +
                std::to_string(k.width) + "x" + std::to_string(k.height));
}

void BuildFeature(Luminance& f, const GrayImage& g, double blur_sigma) {
  vpImage<unsigned char> I = ToVisp(blur_sigma > 0 ? GaussianBlur(g, blur_sigma) : g);
  f.buildFrom(I);
}

}  // namespace

void PhotometricVsOptions::Validate() const {
  auto finite_pos = [](double x) { return std::isfinite(x) && x > 0; };
  if (!finite_pos(gain)) throw Error("PhotometricVsOptions.gain must be positive and finite");
  if (!(std::isfinite(mu) && mu >= 0))
    throw Error("PhotometricVsOptions.mu must be >= 0 and finite");
  if (!finite_pos(depth_m)) throw Error("PhotometricVsOptions.depth_m must be positive and finite");
  if (!finite_pos(v_max)) throw Error("PhotometricVsOptions.v_max must be positive and finite");
  if (border_px < 0) throw Error("PhotometricVsOptions.border_px must be >= 0");
  if (!(std::isfinite(blur_sigma_px) && blur_sigma_px >= 0))
    throw Error("PhotometricVsOptions.blur_sigma_px must be >= 0 and finite");
}

ControllerFactory MakePhotometricVsController(const GrayImage& desired,
                                              const CameraIntrinsics& intrinsics,
                                              const CameraMount& mount,
                                              const PhotometricVsOptions& options) {
  options.Validate();
  intrinsics.Validate();
  CheckSize(desired, intrinsics, "the desired image");
  auto sh = std::make_shared<Shared>();
  sh->intrinsics = intrinsics;
  sh->mount = mount;
  sh->options = options;
  sh->border = kGradientReachPx + options.border_px;
  if (intrinsics.width <= 2 * sh->border + 1 || intrinsics.height <= 2 * sh->border + 1)
    throw Error("MakePhotometricVsController: border_px leaves no pixels");
  sh->desired = std::make_shared<Luminance>(sh->border, intrinsics, options.depth_m);
  BuildFeature(*sh->desired, desired, options.blur_sigma_px);
  const unsigned int n = static_cast<unsigned int>((intrinsics.width - 2 * sh->border) *
                                                   (intrinsics.height - 2 * sh->border));
  CWP_CHECK(sh->desired->getDimension() == n);

  return [sh]() -> VelocityController {
    auto current = std::make_shared<Luminance>(sh->border, sh->intrinsics, sh->options.depth_m);
    return [sh, current](const Observation& obs) -> Eigen::Vector3d {
      CheckSize(obs.image, sh->intrinsics, "the observation's image");
      BuildFeature(*current, obs.image, sh->options.blur_sigma_px);
      vpMatrix L;
      current->interaction(L);  // N x 6: (v_x, v_y, v_z, w_x, w_y, w_z) in C
      vpColVector e;
      current->error(*sh->desired, e);  // I - I*
      const int N = static_cast<int>(L.getRows());
      // H = L_v' L_v, g = L_v' e over the first 3 columns.
      Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      for (int i = 0; i < N; ++i) {
        const Eigen::Vector3d l(L[i][0], L[i][1], L[i][2]);
        H.noalias() += l * l.transpose();
        g += l * e[i];
      }
      Eigen::Matrix3d A = H;
      A.diagonal() *= 1.0 + sh->options.mu;
      Eigen::Vector3d v_C = Eigen::Vector3d::Zero();
      if (A.diagonal().minCoeff() > 0) v_C = -sh->options.gain * A.ldlt().solve(g);
      const Eigen::Matrix3d R_WC = CameraPoseInWorld(obs.true_state, sh->mount).linear();
      Eigen::Vector3d v_W = R_WC * v_C;
      for (int k = 0; k < 3; ++k) {
        if (!std::isfinite(v_W[k])) v_W[k] = 0.0;
        v_W[k] = std::clamp(v_W[k], -sh->options.v_max, sh->options.v_max);
      }
      return v_W;
    };
  };
}

}  // namespace cwp
