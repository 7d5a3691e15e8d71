#pragma once
// Precompiled header of the torch-using targets (CMake target_precompile_headers):
// parsing these libtorch headers is ~80% of each such translation unit's compile
// time on the CI machine (36 of 44 s for dlearning/networks.cc), so they are
// parsed once for cwp_learn and reused by the other torch targets.
#include <torch/autograd.h>
#include <torch/nn/cloneable.h>
#include <torch/nn/functional/activation.h>
#include <torch/nn/functional/pooling.h>
#include <torch/nn/init.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/linear.h>
#include <torch/optim/adam.h>
#include <torch/serialize.h>
#include <torch/types.h>
#include <torch/utils.h>
