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
//
// Real time: the stage blocks and the Riccati recursion's matrices are views (Eigen::Map) into
// storage that only grows (Arena), so once the largest stage shapes were seen a factorisation
// allocates nothing, also for smaller problems in between. The dense reference allocates.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <new>
#include <vector>

namespace rapid::solver::detail {

using MatView = Eigen::Map<Eigen::MatrixXd, Eigen::AlignedMax>;
using VecView = Eigen::Map<Eigen::VectorXd, Eigen::AlignedMax>;

// Points a view at other storage (Eigen's documented way: a Map is trivially destructible).
template <class View, class... Args>
void rebind(View& view, Args... args) {
  new (&view) View(args...);
}

// Storage for views, handed out in aligned pieces (each starts as a fresh Eigen matrix would, so
// kernels see the same alignment). Two passes: begin(true) and take() only count; begin(false)
// grows the storage to that count (content lost) and take() then hands out the pieces in the
// same order. The storage never shrinks.
class Arena {
 public:
  void begin(bool counting) {
    if (!counting && storage_.size() < used_) storage_.resize(used_);
    counting_ = counting;
    used_ = 0;
  }
  double* take(Eigen::Index doubles) {
    constexpr Eigen::Index kAlign = EIGEN_MAX_ALIGN_BYTES > 0 ? EIGEN_MAX_ALIGN_BYTES / 8 : 1;
    double* p = counting_ ? nullptr : storage_.data() + used_;
    used_ += (doubles + kAlign - 1) / kAlign * kAlign;
    return p;
  }

 private:
  Eigen::VectorXd storage_;
  Eigen::Index used_ = 0;
  bool counting_ = true;
};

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
  // t = 0..T-1 (at least T rows, each at least agent_nx.size() long; rows and entries beyond
  // are unused: the solver keeps them so that a smaller problem reuses their storage).
  std::vector<std::vector<int>> agent_nu;
};

// The system by stage blocks (no n x n storage): H's stage blocks and J's stage rows on v_t.
// Views into the system's own storage, sized by set_zero(). Not copyable (views of its own);
// movable: the storage's heap block moves with it, and the moved-from one binds again at its
// next set_zero().
struct CondensedSystem {
  std::vector<MatView> H;   // t = 0..T: (nx_t + nu_t) square, symmetric (both triangles)
  std::vector<MatView> AB;  // t = 0..T-1: nx_{t+1} x (nx_t + nu_t), = -[A_t B_t]
  VecView b{nullptr, 0};    // n
  VecView e{nullptr, 0};    // m
  void set_zero(const StageLayout& L);  // sizes from L, all zero
  // The whole matrices (the dense reference, tests).
  Eigen::MatrixXd dense_H(const StageLayout& L) const;
  Eigen::MatrixXd dense_J(const StageLayout& L) const;

  CondensedSystem() = default;
  CondensedSystem(const CondensedSystem&) = delete;
  CondensedSystem& operator=(const CondensedSystem&) = delete;
  CondensedSystem(CondensedSystem&& o) noexcept { *this = std::move(o); }
  CondensedSystem& operator=(CondensedSystem&& o) noexcept {
    H = std::move(o.H);
    AB = std::move(o.AB);
    rebind(b, o.b.data(), o.b.size());
    rebind(e, o.e.data(), o.e.size());
    arena_ = std::move(o.arena_);
    bound_nx_ = std::move(o.bound_nx_);
    bound_nu_ = std::move(o.bound_nu_);
    bound_m_ = o.bound_m_;
    o.bound_nx_.clear();  // o binds again at its next use
    o.bound_m_ = -1;
    return *this;
  }

 private:
  Arena arena_;
  std::vector<int> bound_nx_, bound_nu_;  // the shapes bound (set_zero rebinds when they change)
  int bound_m_ = -1;
};

// The reference: x = states are eliminated through J's (invertible) state columns, the reduced
// Hessian is factored by one dense LLT.
class DenseKktSolver {
 public:
  // False when the reduced Hessian of H + delta_w I is not positive definite.
  bool factor(const StageLayout& L, const CondensedSystem& s, double delta_w);
  // With the last factor(): the step for s.b, s.e into d (size n) and y (size m).
  bool substitute(const StageLayout& L, const CondensedSystem& s, Eigen::Ref<Eigen::VectorXd> d,
                  Eigen::Ref<Eigen::VectorXd> y);
  bool substitute(const StageLayout& L, const CondensedSystem& s, Eigen::VectorXd& d,
                  Eigen::VectorXd& y) {
    d.resize(L.n);
    y.resize(L.m);
    return substitute(L, s, Eigen::Ref<Eigen::VectorXd>(d), Eigen::Ref<Eigen::VectorXd>(y));
  }
  template <class V>
  bool solve(const StageLayout& L, const CondensedSystem& s, double delta_w, V& d, V& y) {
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
// R_t + B_t^T P_{t+1} B_t per stage; cost linear in T. Allocates nothing once it has seen the
// largest stage shapes (its matrices are views into an Arena).
class RiccatiKktSolver {
 public:
  bool factor(const StageLayout& L, const CondensedSystem& s, double delta_w);
  // With the last factor(): the step for s.b, s.e into d (size n) and y (size m).
  bool substitute(const StageLayout& L, const CondensedSystem& s, Eigen::Ref<Eigen::VectorXd> d,
                  Eigen::Ref<Eigen::VectorXd> y);
  bool substitute(const StageLayout& L, const CondensedSystem& s, Eigen::VectorXd& d,
                  Eigen::VectorXd& y) {
    d.resize(L.n);
    y.resize(L.m);
    return substitute(L, s, Eigen::Ref<Eigen::VectorXd>(d), Eigen::Ref<Eigen::VectorXd>(y));
  }
  template <class V>
  bool solve(const StageLayout& L, const CondensedSystem& s, double delta_w, V& d, V& y) {
    return factor(L, s, delta_w) && substitute(L, s, d, y);
  }

  RiccatiKktSolver() = default;
  RiccatiKktSolver(const RiccatiKktSolver&) = delete;
  RiccatiKktSolver& operator=(const RiccatiKktSolver&) = delete;
  // Movable as CondensedSystem: the views stay valid, the moved-from one binds again.
  RiccatiKktSolver(RiccatiKktSolver&& o) noexcept { *this = std::move(o); }
  RiccatiKktSolver& operator=(RiccatiKktSolver&& o) noexcept {
    st_ = std::move(o.st_);
    bound_nx_ = std::move(o.bound_nx_);
    bound_nu_ = std::move(o.bound_nu_);
    rebind(dx_, o.dx_.data(), o.dx_.size());
    rebind(du_, o.du_.data(), o.du_.size());
    rebind(next_, o.next_.data(), o.next_.size());
    rebind(tmp_, o.tmp_.data(), o.tmp_.size());
    arena_ = std::move(o.arena_);
    o.bound_nx_.clear();
    return *this;
  }

 private:
  struct Stage {
    // S: nu x nx (after the recursion: S~). R holds its Cholesky factor L (lower triangle) after
    // factor(): the LLT is computed in place. W = L^-1 S~ (nu x nx): the feedback gain is
    // K = -L^-T W, never formed. k: L^-1 r after substitute()'s backward pass.
    MatView Q{nullptr, 0, 0}, S{nullptr, 0, 0}, R{nullptr, 0, 0}, A{nullptr, 0, 0},
        B{nullptr, 0, 0}, P{nullptr, 0, 0}, W{nullptr, 0, 0}, PA{nullptr, 0, 0}, PB{nullptr, 0, 0};
    VecView q{nullptr, 0}, r{nullptr, 0}, c{nullptr, 0}, p{nullptr, 0}, k{nullptr, 0},
        h{nullptr, 0};
  };
  void bind(const StageLayout& L);  // the views for L's shapes (when they changed)
  std::vector<Stage> st_;
  std::vector<int> bound_nx_, bound_nu_;  // the shapes bound
  VecView dx_{nullptr, 0}, du_{nullptr, 0}, next_{nullptr, 0}, tmp_{nullptr, 0};
  Arena arena_;
};

}  // namespace rapid::solver::detail
