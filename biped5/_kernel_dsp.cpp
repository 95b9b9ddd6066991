// Double-support dynamics of the compiled kernel (see _kernel.hpp).
//
// Pinocchio's constraint-dynamics templates are `inline`, and GCC instantiates an inline template
// wherever it is called, even where an extern template says that libpinocchio_default has it (a
// minute and 2 GB of compilation for this unit). So this unit does not include their headers
// (pinocchio/algorithm/constrained-dynamics*.hpp): it declares the three templates as those headers
// do (Pinocchio 4) and calls the library's instantiations. hatch_build.py loads the linked kernel
// once, so a declaration that no longer matches the library fails the build, not a walk.
#include "_kernel.hpp"

namespace pinocchio
{
  template<typename Scalar, int Options, template<typename, int> class JointCollectionTpl, class ConstraintModel,
           class ConstraintModelAllocator, class ConstraintData, class ConstraintDataAllocator>
  void initConstraintDynamics(const ModelTpl<Scalar, Options, JointCollectionTpl> & model,
                              DataTpl<Scalar, Options, JointCollectionTpl> & data,
                              const std::vector<ConstraintModel, ConstraintModelAllocator> & contact_models,
                              const std::vector<ConstraintData, ConstraintDataAllocator> & contact_datas);

  template<typename Scalar, int Options, template<typename, int> class JointCollectionTpl, typename ConfigVectorType,
           typename TangentVectorType1, typename TangentVectorType2, class ConstraintModelAllocator,
           class ConstraintDataAllocator>
  const typename DataTpl<Scalar, Options, JointCollectionTpl>::TangentVectorType & constraintDynamics(
    const ModelTpl<Scalar, Options, JointCollectionTpl> & model, DataTpl<Scalar, Options, JointCollectionTpl> & data,
    const Eigen::MatrixBase<ConfigVectorType> & q, const Eigen::MatrixBase<TangentVectorType1> & v,
    const Eigen::MatrixBase<TangentVectorType2> & tau,
    const std::vector<RigidConstraintModelTpl<Scalar, Options>, ConstraintModelAllocator> & contact_models,
    std::vector<RigidConstraintDataTpl<Scalar, Options>, ConstraintDataAllocator> & contact_datas,
    ProximalSettingsTpl<Scalar> & settings);

  template<typename Scalar, int Options, template<typename, int> class JointCollectionTpl,
           class ConstraintModelAllocator, class ConstraintDataAllocator>
  void computeConstraintDynamicsDerivatives(
    const ModelTpl<Scalar, Options, JointCollectionTpl> & model, DataTpl<Scalar, Options, JointCollectionTpl> & data,
    const std::vector<RigidConstraintModelTpl<Scalar, Options>, ConstraintModelAllocator> & contact_models,
    std::vector<RigidConstraintDataTpl<Scalar, Options>, ConstraintDataAllocator> & contact_data,
    const ProximalSettingsTpl<Scalar> & settings);
}  // namespace pinocchio

void biped5::contact_dynamics(const Model & model, Data & data, const ConstraintModels & contacts,
                              ConstraintDatas & datas, pinocchio::ProximalSettings & settings, ConstVector q,
                              ConstVector v, ConstVector tau, bool derivatives)
{
  // on VectorXd, not Ref: the arguments of the library's instantiation
  const Eigen::VectorXd configuration = q, velocity = v, torque = tau;
  pinocchio::constraintDynamics(model, data, configuration, velocity, torque, contacts, datas, settings);
  if (derivatives)
    pinocchio::computeConstraintDynamicsDerivatives(model, data, contacts, datas, settings);
}

void biped5::init_contact_dynamics(const Model & model, Data & data, const ConstraintModels & contacts,
                                   const ConstraintDatas & datas)
{
  pinocchio::initConstraintDynamics(model, data, contacts, datas);
}
