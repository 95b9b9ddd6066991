// Single-support dynamics of the compiled kernel (see _kernel.hpp).
#include "_kernel.hpp"

#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>

void biped5::free_dynamics(const Model & model, Data & data, ConstVector q, ConstVector v, ConstVector tau,
                           bool derivatives)
{
  if (derivatives)
    pinocchio::computeABADerivatives(model, data, q, v, tau);
  else
    pinocchio::aba(model, data, q, v, tau);
}
