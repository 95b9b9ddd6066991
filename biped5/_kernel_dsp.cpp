// Double-support dynamics of the compiled kernel (see _kernel.hpp).
#include "_kernel.hpp"

#include <pinocchio/algorithm/constrained-dynamics-derivatives.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>

void biped5::contact_dynamics(const Model & model, Data & data, const ConstraintModels & contacts,
                              ConstraintDatas & datas, pinocchio::ProximalSettings & settings, ConstVector q,
                              ConstVector v, ConstVector tau, bool derivatives)
{
  pinocchio::constraintDynamics(model, data, q, v, tau, contacts, datas, settings);
  if (derivatives)
    pinocchio::computeConstraintDynamicsDerivatives(model, data, contacts, datas, settings);
}

void biped5::init_contact_dynamics(const Model & model, Data & data, const ConstraintModels & contacts,
                                   const ConstraintDatas & datas)
{
  pinocchio::initConstraintDynamics(model, data, contacts, datas);
}
