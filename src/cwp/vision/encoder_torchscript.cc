// The TorchScript form of psi: a torch.jit module holding the folded network
// (FoldedResNet) and a forward(x) over frames of gray levels, so that PyTorch
// (torch.jit.load) runs the identical image encoder without cwp, the control
// step's peer among them (bench/peers/control_step_peer.py). In its own file: the
// TorchScript compiler's headers are the heaviest of libtorch to compile.
#include <torch/csrc/jit/api/module.h>

#include <sstream>
#include <string>

#include "cwp/core/file_util.h"
#include "cwp/vision/encoder.h"
#include "cwp/vision/encoder_impl.h"

namespace cwp {
namespace fs = std::filesystem;

namespace {

torch::Tensor ToTensor(const std::vector<float>& v, std::vector<int64_t> shape) {
  return torch::from_blob(const_cast<float*>(v.data()), shape, torch::kFloat32).clone();
}

// `base` followed by `suffix`, appended (GCC 12 reports a false -Wrestrict on
// operator+ of a string and a literal).
std::string Join(const std::string& base, const char* suffix) {
  std::string s = base;
  s += suffix;
  return s;
}

// Registers conv `name`'s weight and bias and returns its TorchScript call on `in`.
std::string Conv(torch::jit::Module& m, const std::string& name, const FoldedConv& f,
                 const std::string& in) {
  m.register_buffer(Join(name, "_w"),
                    ToTensor(f.weight, {f.out_channels, f.in_channels, f.kernel, f.kernel}));
  m.register_buffer(Join(name, "_b"), ToTensor(f.bias, {f.out_channels}));
  std::ostringstream s;
  s << "torch.conv2d(" << in << ", self." << name << "_w, self." << name << "_b, [" << f.stride
    << ", " << f.stride << "], [" << f.padding << ", " << f.padding << "])";
  return s.str();
}

}  // namespace

void ImageEncoder::SaveTorchScript(const fs::path& path) const {
  const FoldedResNet net =
      impl_->psi->FoldedLayers(impl_->options.input_width, impl_->options.input_height);
  torch::jit::Module m("cwp_image_encoder");
  std::ostringstream src;
  // x: (N, 1, H, W) gray levels in [0, 255] at the encoder's input size.
  src << "def forward(self, x: Tensor) -> Tensor:\n"
         "    y = (x.float() * (1.0 / 255.0) - 0.5) * 4.0\n"
      << "    y = torch.relu(" << Conv(m, "stem", net.stem, "y") << ")\n"
      << "    y = torch.max_pool2d(y, [3, 3], [2, 2], [1, 1])\n";
  for (size_t k = 0; k < net.blocks.size(); ++k) {
    const FoldedResNet::Block& b = net.blocks[k];
    std::string p = "b";
    p += std::to_string(k);
    src << "    h = torch.relu(" << Conv(m, Join(p, "_c1"), b.conv1, "y") << ")\n"
        << "    h = " << Conv(m, Join(p, "_c2"), b.conv2, "h") << "\n"
        << "    y = torch.relu(h + "
        << (b.downsample ? Conv(m, Join(p, "_ds"), *b.downsample, "y") : std::string("y")) << ")\n";
  }
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> w = net.head_weight;
  m.register_buffer("head_w", torch::from_blob(const_cast<float*>(w.data()), {w.rows(), w.cols()},
                                               torch::kFloat32)
                                  .clone());
  m.register_buffer("head_b", torch::from_blob(const_cast<float*>(net.head_bias.data()),
                                               {net.head_bias.size()}, torch::kFloat32)
                                  .clone());
  src << "    y = y.mean([2, 3])\n"
         "    return torch.matmul(y, self.head_w.t()) + self.head_b\n";
  m.define(src.str());
  FileSet set;
  set.AddWith(path, [&](const fs::path& tmp) { m.save(tmp.string()); });
  set.Commit();
}

}  // namespace cwp
