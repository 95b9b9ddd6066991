// The prediction's substep loop in C++ (biped5.kernel; Predictor._integrate is its Python
// reference, and the tests hold the two together).
//
// One phase of the rollout: semi-implicit Euler substeps v+ = v + h a(q, v, tau),
// q+ = q + h v+ with the sensitivities dv+ = dv + h da/dU, dq+ = dq + h dv+ (or, with
// ``midpoint``, explicit midpoint substeps: a second call at q + h/2 v, v + h/2 a), where
// da/dU = da/dq dq + da/dv dv + da/dtau dtau/dU (Pinocchio's analytical derivatives: ABA in
// single support, constraintDynamics with the rear foot's point contact in double support).
// Every substep's start is written to the force-sample arrays and every interval's end to
// the interval arrays, in place (numpy arrays from Python, row-major).
//
// The model is rebuilt here from the numbers of the Python one (joints revolute about +y,
// placements, inertias, the swing ankle's placement). The dynamics are libpinocchio_default's
// (hatch_build.py), of the Pinocchio version ``pinocchio_version`` names: biped5.kernel refuses
// the kernel under another one.

#include "_kernel.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <stdexcept>
#include <string>

namespace py = pybind11;
using namespace pinocchio;

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixRef = Eigen::Ref<RowMatrix>;
using ConstRowMatrixRef = const Eigen::Ref<const RowMatrix> &;
using VectorRef = Eigen::Ref<Eigen::VectorXd>;
using ConstVectorRef = const Eigen::Ref<const Eigen::VectorXd> &;
using biped5::ConstraintDatas;
using biped5::ConstraintModels;

class Kernel
{
public:
  // parents (nj,), translations (nj, 3), rotations (nj, 9), inertias (nj, 10): mass, lever
  // (3), the rotational inertia about the lever (xx, xy, yy, xz, yz, zz); the swing ankle
  // on joint ``ankle_joint`` at (translation, rotation); gravity (3,) [m/s^2].
  Kernel(
    const Eigen::VectorXi & parents,
    ConstRowMatrixRef translations,
    ConstRowMatrixRef rotations,
    ConstRowMatrixRef inertias,
    int ankle_joint,
    const Eigen::Vector3d & ankle_translation,
    ConstRowMatrixRef ankle_rotation,
    const Eigen::Vector3d & gravity)
  {
    const Eigen::Index nj = parents.size();
    if (translations.rows() != nj || rotations.rows() != nj || inertias.rows() != nj
        || translations.cols() != 3 || rotations.cols() != 9 || inertias.cols() != 10)
      throw std::invalid_argument("Kernel: joint arrays of inconsistent shapes");
    if (ankle_joint < 1 || ankle_joint > nj)
      throw std::invalid_argument("Kernel: the swing ankle's joint is not one of the joints");
    for (Eigen::Index j = 0; j < nj; ++j)
    {
      if (parents[j] < 0 || parents[j] > j)  // joint j + 1 hangs from the universe or a joint before it
        throw std::invalid_argument("Kernel: a joint's parent comes after it");
      const Eigen::Matrix3d R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(
        rotations.row(j).data());
      const SE3 placement(R, translations.row(j).transpose());
      const JointIndex id = model_.addJoint(
        static_cast<JointIndex>(parents[j]), JointModelRY(), placement, "joint" + std::to_string(j + 1));
      const auto & in = inertias.row(j);
      const Symmetric3 rotational(in[4], in[5], in[6], in[7], in[8], in[9]);
      model_.appendBodyToJoint(id, Inertia(in[0], in.segment<3>(1).transpose(), rotational), SE3::Identity());
    }
    model_.gravity.linear(gravity);
    data_ = Data(model_);
    const Eigen::Matrix3d Ra = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(ankle_rotation.data());
    contact_.push_back(RigidConstraintModel(
      CONTACT_3D, model_, static_cast<JointIndex>(ankle_joint), SE3(Ra, ankle_translation), 0, SE3::Identity(),
      LOCAL_WORLD_ALIGNED));
    contact_data_.push_back(RigidConstraintData(contact_[0]));
    biped5::init_contact_dynamics(model_, data_, contact_, contact_data_);
  }

  int nv() const
  {
    return model_.nv;
  }

  // Substeps first..n_total-1 of one phase (dsp: double support on ``anchor`` (x, z) [m]
  // with Baumgarte gains kp = beta^2, kd = 2 alpha). State q, v (nv,), dq, dv (nv, n_u),
  // updated in place to the final state. Move j (held from interval j on, the last to the
  // end): torque taus[j] (nv,), dtau/dU selections[j] (nv rows of (n_c nv, n_u)); the
  // ``external`` generalized torque acts with it (not in the ankle torque). Substep s is
  // sample row s + offset (after a predicted impact the impact's own sample comes first);
  // intervals of n_sub substeps.
  void integrate(
    bool dsp,
    int first,
    int offset,
    int n_total,
    int n_sub,
    int n_c,
    double h,
    bool midpoint,
    bool derivatives,
    VectorRef q,
    VectorRef v,
    RowMatrixRef dq,
    RowMatrixRef dv,
    ConstRowMatrixRef taus,
    ConstRowMatrixRef selections,
    ConstVectorRef external,
    const Eigen::Vector2d & anchor,
    double kp,
    double kd,
    RowMatrixRef s_q,
    RowMatrixRef s_v,
    RowMatrixRef s_a,
    RowMatrixRef s_rear,
    RowMatrixRef s_dq,
    RowMatrixRef s_dv,
    RowMatrixRef s_da,
    RowMatrixRef s_drear,
    VectorRef s_ankle,
    RowMatrixRef s_ankle_dU,
    RowMatrixRef i_q,
    RowMatrixRef i_v,
    RowMatrixRef i_dq,
    RowMatrixRef i_dv)
  {
    const int nv = model_.nv;
    const Eigen::Index n_u = selections.cols();
    if (q.size() != nv || v.size() != nv || external.size() != nv || taus.rows() != n_c || taus.cols() != nv
        || selections.rows() != n_c * nv)
      throw std::invalid_argument("Kernel.integrate: state or move arrays of inconsistent shapes");
    // Eigen does not check indices here (NDEBUG): every array is checked before a write
    const Eigen::Index rows = n_total + offset, intervals = n_sub > 0 ? n_total / n_sub : 0;
    bool fits = first >= 0 && offset >= 0 && n_sub >= 1 && n_c >= 1 && first <= n_total
                && s_q.rows() >= rows && s_v.rows() >= rows && s_a.rows() >= rows && s_rear.rows() >= rows
                && s_ankle.size() >= rows && s_ankle_dU.rows() >= rows && s_q.cols() == nv && s_v.cols() == nv
                && s_a.cols() == nv && s_rear.cols() == 2 && s_ankle_dU.cols() == n_u && i_q.rows() >= intervals
                && i_v.rows() >= intervals && i_q.cols() == nv && i_v.cols() == nv;
    if (derivatives)
      fits = fits && dq.rows() == nv && dv.rows() == nv && dq.cols() == n_u && dv.cols() == n_u
             && s_dq.rows() >= rows * nv && s_dv.rows() >= rows * nv && s_da.rows() >= rows * nv
             && s_drear.rows() >= rows * 2 && s_dq.cols() == n_u && s_dv.cols() == n_u && s_da.cols() == n_u
             && s_drear.cols() == n_u && i_dq.rows() >= intervals * nv && i_dv.rows() >= intervals * nv
             && i_dq.cols() == n_u && i_dv.cols() == n_u;
    if (!fits)
      throw std::invalid_argument("Kernel.integrate: output arrays too small or of the wrong widths");
    if (dsp)
    {
      RigidConstraintModel & c = contact_[0];
      c.joint2_placement = SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(anchor[0], 0.0, anchor[1]));
      c.m_baumgarte_parameters.Kp = kp;
      c.m_baumgarte_parameters.Kd = kd;
    }
    Eigen::VectorXd tau(nv), q_m(nv), v_m(nv);
    Eigen::MatrixXd da_dU(nv, n_u), d_rear(2, n_u), dq_m, dv_m;
    auto dynamics = [&](ConstVectorRef q_, ConstVectorRef v_) {
      if (dsp)
        biped5::contact_dynamics(model_, data_, contact_, contact_data_, settings_, q_, v_, tau, derivatives);
      else
        biped5::free_dynamics(model_, data_, q_, v_, tau, derivatives);
    };
    // da/dU = da/dq dq + da/dv dv + da/dtau dtau/dU from the last dynamics call's partials
    auto acceleration_dU = [&](const auto & dq_, const auto & dv_, const auto & selection) {
      da_dU.noalias() = data_.ddq_dq * dq_;
      da_dU.noalias() += data_.ddq_dv * dv_;
      if (dsp)
        da_dU.noalias() += data_.ddq_dtau * selection;
      else
        da_dU.noalias() += data_.Minv * selection;
    };
    for (int s = first; s < n_total; ++s)
    {
      const int i = s / n_sub;
      const int j = i < n_c - 1 ? i : n_c - 1;
      const auto selection = selections.middleRows(j * nv, nv);
      const int n = s + offset;
      tau = taus.row(j).transpose() + external;
      dynamics(q, v);
      s_q.row(n) = q.transpose();
      s_v.row(n) = v.transpose();
      s_a.row(n) = data_.ddq.transpose();
      s_ankle[n] = taus(j, 0);
      s_ankle_dU.row(n) = selection.row(0);
      if (dsp)
        s_rear.row(n) << data_.lambda_c[0], data_.lambda_c[2];
      else
        s_rear.row(n).setZero();
      if (derivatives)
      {
        acceleration_dU(dq, dv, selection);
        if (dsp)
        {
          for (int r = 0; r < 2; ++r)
          {
            const int row = 2 * r;  // lambda's x and z rows
            d_rear.row(r).noalias() = data_.dlambda_dq.row(row) * dq;
            d_rear.row(r).noalias() += data_.dlambda_dv.row(row) * dv;
            d_rear.row(r).noalias() += data_.dlambda_dtau.row(row) * selection;
          }
        }
        else
          d_rear.setZero();
        s_dq.middleRows(n * nv, nv) = dq;
        s_dv.middleRows(n * nv, nv) = dv;
        s_da.middleRows(n * nv, nv) = da_dU;
        s_drear.middleRows(n * 2, 2) = d_rear;
      }
      if (midpoint)
      {
        // explicit midpoint: q_m = q + h/2 v, v_m = v + h/2 a; v+ = v + h a(q_m, v_m), q+ = q + h v_m
        q_m = q + 0.5 * h * v;
        v_m = v + 0.5 * h * data_.ddq;
        if (derivatives)
        {
          dq_m = dq + 0.5 * h * dv;
          dv_m = dv + 0.5 * h * da_dU;
        }
        dynamics(q_m, v_m);
        q += h * v_m;
        v += h * data_.ddq;
        if (derivatives)
        {
          acceleration_dU(dq_m, dv_m, selection);
          dq += h * dv_m;
          dv += h * da_dU;
        }
      }
      else
      {
        v += h * data_.ddq;
        q += h * v;
        if (derivatives)
        {
          dv += h * da_dU;
          dq += h * dv;
        }
      }
      if ((s + 1) % n_sub == 0)
      {
        i_q.row(i) = q.transpose();
        i_v.row(i) = v.transpose();
        if (derivatives)
        {
          i_dq.middleRows(i * nv, nv) = dq;
          i_dv.middleRows(i * nv, nv) = dv;
        }
      }
    }
  }

private:
  Model model_;
  Data data_;
  ConstraintModels contact_;
  ConstraintDatas contact_data_;
  ProximalSettings settings_{1e-14, 1e-8, 10};  // as dynamics._RearFootConstraint's
};

PYBIND11_MODULE(_kernel, m)
{
  m.doc() = "The prediction's substep loop in C++ (see biped5.kernel).";
  m.attr("pinocchio_version") = PINOCCHIO_VERSION;  // of the headers and library it was built on
  py::class_<Kernel>(m, "Kernel")
    .def(
      py::init<
        const Eigen::VectorXi &, ConstRowMatrixRef, ConstRowMatrixRef, ConstRowMatrixRef, int,
        const Eigen::Vector3d &, ConstRowMatrixRef, const Eigen::Vector3d &>())
    .def_property_readonly("nv", &Kernel::nv)
    .def("integrate", &Kernel::integrate);
}
