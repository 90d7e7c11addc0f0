// Timing of Pinocchio's dynamics kernels, the reference side of the project's dynamics
// benchmark. Built and run by build_and_run.sh beside this file, against the headers and
// shared libraries that the `pin` wheel (and its cmeel dependencies) install in the venv.
//
//   bench URDF BASE FRAME [--states N] [--reps R] [--warmup W] [--name NAME] [--seed S]
//
//   BASE  spatial: a JointModelComposite PX PY PZ RZ RY RX as the root joint (the project's
//                  spatial virtual-joint base, q = [x, y, z, yaw, pitch, roll]);
//         planar:  a composite PX PZ RY;
//         none:    the URDF as it is (Draco's URDF has its own virtual joints).
//   FRAME the frame whose Jacobian is timed (a URDF link or fixed-joint name).
//
// N random states (default 10,000) are drawn once: positions uniform inside the joint limits
// (clipped to [-pi, pi] rad / [-1, 1] m; base pitch in [-1, 1]), velocities and accelerations
// uniform in [-2, 2]. Each kernel is run over all states W times as warm-up (default 1), then
// timed over all states R times (default 5); ns_per_call is the median over the R passes of
// the pass's mean time per call (ns_per_call_min: the fastest pass). Kernels:
//   rnea                   rnea(model, data, q, v, a)
//   rnea_derivatives       computeRNEADerivatives(model, data, q, v, a, dtau_dq, dtau_dv, dtau_da)
//   crba                   crba(model, data, q) with the default convention; Pinocchio fills
//                          the upper triangle only, and it is timed as is
//   frame_jacobian         computeFrameJacobian(model, data, q, frame, LOCAL_WORLD_ALIGNED, J):
//                          forward kinematics of the frame's supporting chain plus its Jacobian,
//                          from q alone
//   frame_jacobian_all     computeJointJacobians(model, data, q) (kinematics and Jacobians of
//                          the whole tree) + getFrameJacobian(..., LOCAL_WORLD_ALIGNED, J)
// One JSON object per kernel goes to stdout, one a line.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "pinocchio/parsers/urdf.hpp"

#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/joint-configuration.hpp"
#include "pinocchio/algorithm/kinematics.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/algorithm/rnea-derivatives.hpp"
#include "pinocchio/multibody.hpp"

namespace
{

  using pinocchio::Data;
  using pinocchio::Model;
  using Clock = std::chrono::steady_clock;

#ifdef PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
  const char * const kBuild = "wheel"; // the algorithms compiled into the wheel's library
#else
  const char * const kBuild = "headers"; // the algorithms compiled here from the headers
#endif

  // Keeps results observable so that the optimiser cannot drop a timed call.
  volatile double g_sink = 0.0;

  struct Args
  {
    std::string urdf, base, frame, name;
    int states = 10000, reps = 5, warmup = 1;
    std::uint64_t seed = 0;
  };

  [[noreturn]] void usage(const char * msg)
  {
    std::fprintf(
      stderr,
      "error: %s\nusage: bench URDF spatial|planar|none FRAME [--states N] [--reps R] "
      "[--warmup W] [--name NAME] [--seed S]\n",
      msg);
    std::exit(2);
  }

  Args parse_args(int argc, char ** argv)
  {
    Args a;
    std::vector<std::string> pos;
    for (int i = 1; i < argc; ++i)
    {
      std::string s = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc)
          usage(("missing value after " + s).c_str());
        return argv[++i];
      };
      if (s == "--states")
        a.states = std::stoi(value());
      else if (s == "--reps")
        a.reps = std::stoi(value());
      else if (s == "--warmup")
        a.warmup = std::stoi(value());
      else if (s == "--name")
        a.name = value();
      else if (s == "--seed")
        a.seed = std::stoull(value());
      else if (s.rfind("--", 0) == 0)
        usage(("unknown option " + s).c_str());
      else
        pos.push_back(s);
    }
    if (pos.size() != 3)
      usage("expected URDF, BASE and FRAME");
    a.urdf = pos[0];
    a.base = pos[1];
    a.frame = pos[2];
    if (a.base != "spatial" && a.base != "planar" && a.base != "none")
      usage("BASE must be spatial, planar or none");
    if (a.states < 1 || a.reps < 1 || a.warmup < 0)
      usage("--states and --reps must be >= 1, --warmup >= 0");
    if (a.name.empty())
    {
      std::string n = a.urdf.substr(a.urdf.find_last_of('/') + 1);
      if (n.size() > 5 && n.compare(n.size() - 5, 5, ".urdf") == 0)
        n.resize(n.size() - 5);
      a.name = n;
    }
    return a;
  }

  Model load_model(const Args & a)
  {
    Model model;
    if (a.base == "none")
    {
      pinocchio::urdf::buildModel(a.urdf, model);
      return model;
    }
    pinocchio::JointModelComposite base;
    if (a.base == "spatial")
    {
      base.addJoint(pinocchio::JointModelPX());
      base.addJoint(pinocchio::JointModelPY());
      base.addJoint(pinocchio::JointModelPZ());
      base.addJoint(pinocchio::JointModelRZ());
      base.addJoint(pinocchio::JointModelRY());
      base.addJoint(pinocchio::JointModelRX());
    }
    else
    {
      base.addJoint(pinocchio::JointModelPX());
      base.addJoint(pinocchio::JointModelPZ());
      base.addJoint(pinocchio::JointModelRY());
    }
    pinocchio::urdf::buildModel(a.urdf, Model::JointModel(base), "ctbench_base", model);
    return model;
  }

  struct States
  {
    std::vector<Eigen::VectorXd> q, v, a;
  };

  // Random states as described at the top of the file.
  States make_states(const Model & model, const Args & args)
  {
    std::mt19937_64 rng(args.seed);
    auto uniform = [&](double lo, double hi) {
      return std::uniform_real_distribution<double>(lo, hi)(rng);
    };
    States s;
    for (int k = 0; k < args.states; ++k)
    {
      Eigen::VectorXd q = pinocchio::neutral(model);
      for (pinocchio::JointIndex j = 1; j < (pinocchio::JointIndex)model.njoints; ++j)
      {
        const auto & jm = model.joints[j];
        const std::string kind = jm.shortname();
        const int iq = jm.idx_q();
        if (j == 1 && args.base != "none")
        {
          // composite base: translations, then rotations (pitch = base_ry kept in [-1, 1])
          const int nt = args.base == "spatial" ? 3 : 2;
          for (int i = 0; i < jm.nq(); ++i)
          {
            const bool pitch = (args.base == "spatial" && i == 4) || (args.base == "planar" && i == 2);
            q[iq + i] = i < nt ? uniform(-1, 1) : pitch ? uniform(-1, 1) : uniform(-M_PI, M_PI);
          }
        }
        else if (jm.nq() == 2 && jm.nv() == 1)
        {
          // continuous (unbounded revolute) joint: (cos, sin)
          const double t = uniform(-M_PI, M_PI);
          q[iq] = std::cos(t);
          q[iq + 1] = std::sin(t);
        }
        else if (jm.nq() == 1)
        {
          const bool prismatic = kind.find("JointModelP") == 0;
          const double box = prismatic ? 1.0 : M_PI;
          double lo = std::max(model.lowerPositionLimit[iq], -box);
          double hi = std::min(model.upperPositionLimit[iq], box);
          if (!(lo < hi))
          {
            lo = model.lowerPositionLimit[iq];
            hi = model.upperPositionLimit[iq];
          }
          q[iq] = uniform(lo, hi);
        }
        else
        {
          throw std::runtime_error("unsupported joint type " + kind);
        }
      }
      Eigen::VectorXd v(model.nv), acc(model.nv);
      for (int i = 0; i < model.nv; ++i)
        v[i] = uniform(-2, 2);
      for (int i = 0; i < model.nv; ++i)
        acc[i] = uniform(-2, 2);
      s.q.push_back(q);
      s.v.push_back(v);
      s.a.push_back(acc);
    }
    return s;
  }

  // Runs `call(k)` for every state k, warmup times untimed, then reps timed passes.
  // Returns {median, min} of the per-pass mean ns per call.
  template<typename F>
  std::pair<double, double> time_kernel(int n, int warmup, int reps, F && call)
  {
    for (int w = 0; w < warmup; ++w)
      for (int k = 0; k < n; ++k)
        call(k);
    std::vector<double> per_call;
    for (int r = 0; r < reps; ++r)
    {
      const auto t0 = Clock::now();
      for (int k = 0; k < n; ++k)
        call(k);
      const auto t1 = Clock::now();
      per_call.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / n);
    }
    std::sort(per_call.begin(), per_call.end());
    const std::size_t m = per_call.size();
    const double median = m % 2 ? per_call[m / 2] : 0.5 * (per_call[m / 2 - 1] + per_call[m / 2]);
    return {median, per_call.front()};
  }

  void emit(
    const Args & a, const Model & model, const char * kernel, std::pair<double, double> t,
    const std::string & extra = "")
  {
    std::printf(
      "{\"robot\":\"%s\",\"kernel\":\"%s\",\"ns_per_call\":%.1f,\"ns_per_call_min\":%.1f,"
      "\"states\":%d,\"reps\":%d,\"nv\":%d,\"base\":\"%s\",\"build\":\"%s\",\"pinocchio\":\"%s\"%s}\n",
      a.name.c_str(), kernel, t.first, t.second, a.states, a.reps, model.nv, a.base.c_str(), kBuild,
      PINOCCHIO_VERSION, extra.c_str());
    std::fflush(stdout);
  }

} // namespace

int main(int argc, char ** argv)
{
  const Args args = parse_args(argc, argv);
  Model model;
  try
  {
    model = load_model(args);
  }
  catch (const std::exception & e)
  {
    std::fprintf(stderr, "error: cannot load %s: %s\n", args.urdf.c_str(), e.what());
    return 1;
  }
  if (!model.existFrame(args.frame))
  {
    std::fprintf(stderr, "error: no frame named %s in %s\n", args.frame.c_str(), args.urdf.c_str());
    return 1;
  }
  const pinocchio::FrameIndex fid = model.existFrame(args.frame, pinocchio::BODY)
                                      ? model.getFrameId(args.frame, pinocchio::BODY)
                                      : model.getFrameId(args.frame);
  Data data(model);
  const States s = make_states(model, args);
  const int n = args.states;

  emit(args, model, "rnea", time_kernel(n, args.warmup, args.reps, [&](int k) {
         pinocchio::rnea(model, data, s.q[k], s.v[k], s.a[k]);
         g_sink = g_sink + data.tau[0];
       }));

  Eigen::MatrixXd dtau_dq = Eigen::MatrixXd::Zero(model.nv, model.nv);
  Eigen::MatrixXd dtau_dv = Eigen::MatrixXd::Zero(model.nv, model.nv);
  Eigen::MatrixXd dtau_da = Eigen::MatrixXd::Zero(model.nv, model.nv);
  emit(args, model, "rnea_derivatives", time_kernel(n, args.warmup, args.reps, [&](int k) {
         pinocchio::computeRNEADerivatives(model, data, s.q[k], s.v[k], s.a[k], dtau_dq, dtau_dv,
                                           dtau_da);
         g_sink = g_sink + dtau_dq(0, model.nv - 1) + dtau_dv(0, 0) + dtau_da(0, 0);
       }));

  emit(args, model, "crba", time_kernel(n, args.warmup, args.reps, [&](int k) {
         pinocchio::crba(model, data, s.q[k]);
         g_sink = g_sink + data.M(0, model.nv - 1);
       }));

  const std::string frame_json = ",\"frame\":\"" + args.frame + "\"";
  pinocchio::Data::Matrix6x J(6, model.nv);
  J.setZero();
  emit(
    args, model, "frame_jacobian",
    time_kernel(
      n, args.warmup, args.reps,
      [&](int k) {
        pinocchio::computeFrameJacobian(model, data, s.q[k], fid, pinocchio::LOCAL_WORLD_ALIGNED, J);
        g_sink = g_sink + J(0, model.nv - 1);
      }),
    frame_json + ",\"method\":\"computeFrameJacobian\"");

  J.setZero();
  emit(
    args, model, "frame_jacobian_all",
    time_kernel(
      n, args.warmup, args.reps,
      [&](int k) {
        pinocchio::computeJointJacobians(model, data, s.q[k]);
        pinocchio::getFrameJacobian(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED, J);
        g_sink = g_sink + J(0, model.nv - 1);
      }),
    frame_json + ",\"method\":\"computeJointJacobians+getFrameJacobian\"");
  return 0;
}
