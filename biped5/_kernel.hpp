// Shared by the compiled kernel's three translation units (compiled side by side by
// hatch_build.py): the types, and the two dynamics calls each defined in a unit of its own.
#pragma once

#include <pinocchio/multibody.hpp>
// (after multibody)
#include <pinocchio/algorithm/proximal.hpp>
#include <pinocchio/constraints.hpp>

namespace biped5
{
  using pinocchio::Data;
  using pinocchio::Model;
  using ConstraintModels = PINOCCHIO_STD_VECTOR_WITH_EIGEN_ALLOCATOR(pinocchio::RigidConstraintModel);
  using ConstraintDatas = PINOCCHIO_STD_VECTOR_WITH_EIGEN_ALLOCATOR(pinocchio::RigidConstraintData);
  using ConstVector = const Eigen::Ref<const Eigen::VectorXd> &;

  // Single support (_kernel_ssp.cpp): ABA, data.ddq; with derivatives computeABADerivatives,
  // also data.ddq_dq, data.ddq_dv and data.Minv (= d ddq / d tau).
  void free_dynamics(const Model & model, Data & data, ConstVector q, ConstVector v, ConstVector tau, bool derivatives);

  // Double support (_kernel_dsp.cpp): constraintDynamics, data.ddq and data.lambda_c; with
  // derivatives also data.ddq_dq, ddq_dv, ddq_dtau, dlambda_dq, dlambda_dv, dlambda_dtau.
  void contact_dynamics(const Model & model, Data & data, const ConstraintModels & contacts, ConstraintDatas & datas,
                        pinocchio::ProximalSettings & settings, ConstVector q, ConstVector v, ConstVector tau,
                        bool derivatives);

  void init_contact_dynamics(const Model & model, Data & data, const ConstraintModels & contacts,
                             const ConstraintDatas & datas);
}  // namespace biped5
