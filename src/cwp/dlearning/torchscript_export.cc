// The TorchScript form of a policy: a torch.jit module with the same weights and a
// forward(x) -> u, so that PyTorch (torch.jit.load) and libtorch programs run the
// learned policy without cwp. Kept in its own file: the TorchScript compiler's
// headers are the heaviest of libtorch to compile.
#include <torch/csrc/jit/api/module.h>
#include <torch/csrc/jit/serialization/import.h>

#include <sstream>
#include <string>

#include "cwp/core/error.h"
#include "cwp/dlearning/networks.h"

namespace cwp {
namespace fs = std::filesystem;

namespace {

// Builds forward() for the perceptron's layers: "w<k>", "b<k>" are the k-th
// Linear's weight and bias, with a ReLU between layers (learn/mlp.cc).
std::string ForwardSource(int num_linear, bool homogeneous) {
  std::ostringstream s;
  s << "def net(self, h: Tensor) -> Tensor:\n";
  for (int k = 0; k < num_linear; ++k) {
    s << "    h = torch.matmul(h, self.w" << k << ".t()) + self.b" << k << "\n";
    if (k + 1 < num_linear) s << "    h = torch.relu(h)\n";
  }
  s << "    return h\n\n";
  s << "def forward(self, x: Tensor) -> Tensor:\n"
       "    x = x.double()\n"
       "    if x.dim() == 1:\n"
       "        return self.act(x.unsqueeze(0)).squeeze(0)\n"
       "    return self.act(x)\n\n";
  s << "def act(self, x: Tensor) -> Tensor:\n"
       "    xs = x / self.x_scale\n";
  if (homogeneous) {
    s << "    r = torch.sqrt((xs * xs).sum(1, keepdim=True))\n"
         "    residual = r * self.net(xs / torch.clamp(r, min=1e-12))\n";
  } else {
    s << "    residual = self.net(xs) - self.net(torch.zeros_like(xs[0:1]))\n";
  }
  s << "    return self.u_max * torch.tanh(torch.matmul(x, self.linear_t) + residual)\n";
  return s.str();
}

}  // namespace

std::string SavePolicyTorchScript(const Policy::Impl& policy, const fs::path& path, FileSet& set) {
  torch::jit::Module m("cwp_policy");
  m.register_buffer("x_scale", policy.x_scale_t.detach().clone());
  m.register_buffer("u_max", policy.u_max_t.detach().clone());
  m.register_buffer("linear_t", policy.linear_t.detach().clone());
  const auto params = policy.net->parameters();
  CWP_CHECK(params.size() % 2 == 0 && !params.empty());
  const int num_linear = static_cast<int>(params.size() / 2);
  for (int k = 0; k < num_linear; ++k) {
    // Appended, not "w" + std::to_string(k): GCC 12 reports a false -Wrestrict there.
    std::string weight = "w", bias = "b";
    weight += std::to_string(k);
    bias += std::to_string(k);
    m.register_buffer(weight, params[2 * k].detach().clone());
    m.register_buffer(bias, params[2 * k + 1].detach().clone());
  }
  m.define(ForwardSource(num_linear, policy.homogeneous));
  return set.AddWith(path, [&](const fs::path& tmp) { m.save(tmp.string()); });
}

}  // namespace cwp
