#pragma once
// Internal: the condensed Newton system of the interior-point solver and its two factorisations.
//
// Unknowns in stage order: stage t = 0..T holds v_t = (x_t, u_t) of every planned agent, x_t the
// states at t (none at t = 0: x_0 is data) and u_t the free controls at t (none at t = T) followed
// by the slacks of the soft rows of stage t. The equality rows are the dynamics, stage t's rows
// (x_{t+1} - f(x_t, u_t) = 0, t = 0..T-1) in the order of x_{t+1}; their Jacobian is
// [-A_t, -B_t] on v_t and I on x_{t+1}. Inequality rows are already condensed into H, which is
// then block diagonal over the stages (every row and cost couples one stage only).
//
// The system:  (H + delta_w I) d + J^T y = b,  J d = e.
// It has the inertia an interior-point step needs exactly when the reduced Hessian Z^T H Z (Z a
// null-space basis of J) is positive definite: a failed LLT says it is not.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <vector>

namespace rapid::solver::detail {

struct StageLayout {
  int T = 0;
  std::vector<int> nx, nu, offset;  // t = 0..T: sizes and start of v_t in the stage order
  std::vector<int> row;             // t = 0..T-1: first dynamics row of stage t
  int n = 0, m = 0;                 // unknowns, equality rows
  // Optional, the agents' blocks: x_t is agent_nx[0], agent_nx[1], ... (t >= 1) and u_t starts
  // with agent_nu[t][0], agent_nu[t][1], ... (free controls; slacks after). When given, A_t and
  // B_t are block diagonal by agent (each agent's dynamics are its own) and the Riccati
  // recursion uses it; empty: A_t, B_t dense.
  std::vector<int> agent_nx;
  std::vector<std::vector<int>> agent_nu;  // t = 0..T-1
};

// The system by stage blocks (no n x n storage): H's stage blocks and J's stage rows on v_t.
struct CondensedSystem {
  std::vector<Eigen::MatrixXd> H;   // t = 0..T: (nx_t + nu_t) square, symmetric (both triangles)
  std::vector<Eigen::MatrixXd> AB;  // t = 0..T-1: nx_{t+1} x (nx_t + nu_t), = -[A_t B_t]
  Eigen::VectorXd b;                // n
  Eigen::VectorXd e;                // m
  void set_zero(const StageLayout& L);  // sizes from L, all zero
  // The whole matrices (the dense reference, tests).
  Eigen::MatrixXd dense_H(const StageLayout& L) const;
  Eigen::MatrixXd dense_J(const StageLayout& L) const;
};

// The reference: x = states are eliminated through J's (invertible) state columns, the reduced
// Hessian is factored by one dense LLT.
class DenseKktSolver {
 public:
  // False when the reduced Hessian of H + delta_w I is not positive definite.
  bool factor(const StageLayout& L, const CondensedSystem& s, double delta_w);
  // With the last factor(): the step for s.b, s.e.
  bool substitute(const StageLayout& L, const CondensedSystem& s, Eigen::VectorXd& d,
                  Eigen::VectorXd& y);
  bool solve(const StageLayout& L, const CondensedSystem& s, double delta_w, Eigen::VectorXd& d,
             Eigen::VectorXd& y) {
    return factor(L, s, delta_w) && substitute(L, s, d, y);
  }

 private:
  std::vector<int> xs_, us_;
  double delta_w_ = 0;
  Eigen::MatrixXd H_, J_, Jx_, Ju_, Z_, HZ_, R_;
  Eigen::VectorXd p_, r_;
  Eigen::PartialPivLU<Eigen::MatrixXd> lu_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

// The stage-wise factorisation: a Riccati recursion over the T + 1 dense stage blocks, one LLT of
// R_t + B_t^T P_{t+1} B_t per stage; cost linear in T.
class RiccatiKktSolver {
 public:
  bool factor(const StageLayout& L, const CondensedSystem& s, double delta_w);
  bool substitute(const StageLayout& L, const CondensedSystem& s, Eigen::VectorXd& d,
                  Eigen::VectorXd& y);
  bool solve(const StageLayout& L, const CondensedSystem& s, double delta_w, Eigen::VectorXd& d,
             Eigen::VectorXd& y) {
    return factor(L, s, delta_w) && substitute(L, s, d, y);
  }

 private:
  struct Stage {
    Eigen::MatrixXd Q, S, R, A, B, P, K, PA, PB;  // S: nu x nx (after the recursion: S~)
    Eigen::VectorXd q, r, c, p, k, h;
    Eigen::LLT<Eigen::MatrixXd> llt;
  };
  std::vector<Stage> st_;
  Eigen::VectorXd dx_, du_, next_;
};

}  // namespace rapid::solver::detail
