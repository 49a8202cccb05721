#pragma once
// Internal: an OcpProblem as an Ipopt TNLP with exact sparse Jacobian and Hessian of the
// Lagrangian. Sparsity is built once in the constructor; the callbacks allocate nothing and
// never throw. Layout: see ocp_problem.hpp.
#include <IpTNLP.hpp>
#include <chrono>
#include <optional>
#include <string>
#include <vector>

#include "ocp_problem.hpp"

namespace rapid::solver::detail {

struct OcpKkt {
  double constraint_violation = 0;  // unscaled, max norm
  double dual_infeasibility = 0;    // unscaled, max norm
  double complementarity = 0;       // unscaled, max norm
  double residual() const;          // max of the three
};

class OcpTnlp final : public Ipopt::TNLP {
 public:
  explicit OcpTnlp(const OcpProblem& problem);
  // Re-initialises this object for `problem`: afterwards it is as OcpTnlp(problem) would be (no
  // start, not finalized), but every buffer is reused, the copy of the problem included (an
  // agent's into one of the same state size), so nothing is allocated once problems as large
  // were seen: the interior-point solver's workspace keeps one (solver/src/ipm).
  void reset(const OcpProblem& problem);

  int num_variables() const { return n_ + static_cast<int>(soft_rows_.size()); }
  // Largest slack of the soft rows at the last solution (0: no nominal constraint violated).
  double max_slack() const { return max_slack_; }
  int num_constraints() const { return m_; }

  // The starting point: primal from `start` (agents matched by id; missing ones cold), duals too
  // when start.has_duals.
  void set_start(const OcpSolution& start);
  void set_deadline(std::optional<std::chrono::steady_clock::time_point> deadline) {
    deadline_ = deadline;
  }

  // The problem as solved (a copy) and the starting point handed to Ipopt, flat in the layout of
  // ocp_problem.hpp (slacks last); the duals count only when start_has_duals().
  const OcpProblem& problem() const { return problem_; }
  const std::vector<double>& start_x() const { return start_x_; }
  const std::vector<double>& start_z_l() const { return start_zl_; }
  const std::vector<double>& start_z_u() const { return start_zu_; }
  const std::vector<double>& start_lambda() const { return start_lambda_; }
  bool start_has_duals() const { return start_has_duals_; }
  // A flat starting point as start_x() etc. give it (a recorded start: tests/judge). Sizes must
  // be num_variables() and num_constraints().
  void set_start_flat(const std::vector<double>& x, const std::vector<double>& z_l,
                      const std::vector<double>& z_u, const std::vector<double>& lambda,
                      bool has_duals);
  // The final point of a solve by another solver (the ipm solver: solve_runner.cpp), recorded as
  // finalize_solution records Ipopt's; flat as final_x() etc. (sizes as set_start_flat's).
  void set_result(const std::vector<double>& x, const std::vector<double>& z_l,
                  const std::vector<double>& z_u, const std::vector<double>& lambda,
                  double objective, int iterations, const OcpKkt& kkt, bool deadline_hit);
  // Rows of the collision and half-plane constraints (first row, count).
  int collision_row() const { return coll_row_; }
  int half_plane_row() const { return half_row_; }

  // After a solve.
  bool finalized() const { return finalized_; }
  // Ipopt's final primal-dual point, flat (as start_x() etc.).
  const std::vector<double>& final_x() const { return final_x_; }
  const std::vector<double>& final_z_l() const { return final_zl_; }
  const std::vector<double>& final_z_u() const { return final_zu_; }
  const std::vector<double>& final_lambda() const { return final_lambda_; }
  const OcpSolution& solution() const { return solution_; }
  double objective() const { return objective_; }
  const OcpKkt& kkt() const { return kkt_; }
  Ipopt::SolverReturn solver_return() const { return solver_return_; }
  int iterations() const { return iterations_; }
  bool deadline_hit() const { return deadline_hit_; }

  // Flat vector <-> keyed solution.
  void pack(const OcpSolution& s, double* x, double* zl, double* zu, double* lambda) const;
  OcpSolution unpack(const double* x, const double* zl, const double* zu,
                     const double* lambda) const;
  // Max violation of bounds and constraints at a flat point (our own check).
  double violation(const double* x);

  // Ipopt's interface.
  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac_g,
                    Ipopt::Index& nnz_h_lag, IndexStyleEnum& index_style) override;
  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* x_l, Ipopt::Number* x_u, Ipopt::Index m,
                       Ipopt::Number* g_l, Ipopt::Number* g_u) override;
  bool get_starting_point(Ipopt::Index n, bool init_x, Ipopt::Number* x, bool init_z,
                          Ipopt::Number* z_L, Ipopt::Number* z_U, Ipopt::Index m, bool init_lambda,
                          Ipopt::Number* lambda) override;
  bool eval_f(Ipopt::Index n, const Ipopt::Number* x, bool new_x,
              Ipopt::Number& obj_value) override;
  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number* x, bool new_x,
                   Ipopt::Number* grad_f) override;
  bool eval_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m,
              Ipopt::Number* g) override;
  bool eval_jac_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m,
                  Ipopt::Index nele_jac, Ipopt::Index* iRow, Ipopt::Index* jCol,
                  Ipopt::Number* values) override;
  bool eval_h(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Number obj_factor,
              Ipopt::Index m, const Ipopt::Number* lambda, bool new_lambda, Ipopt::Index nele_hess,
              Ipopt::Index* iRow, Ipopt::Index* jCol, Ipopt::Number* values) override;
  void finalize_solution(Ipopt::SolverReturn status, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number* z_L, const Ipopt::Number* z_U, Ipopt::Index m,
                         const Ipopt::Number* g, const Ipopt::Number* lambda,
                         Ipopt::Number obj_value, const Ipopt::IpoptData* ip_data,
                         Ipopt::IpoptCalculatedQuantities* ip_cq) override;
  bool intermediate_callback(Ipopt::AlgorithmMode mode, Ipopt::Index iter, Ipopt::Number obj_value,
                             Ipopt::Number inf_pr, Ipopt::Number inf_du, Ipopt::Number mu,
                             Ipopt::Number d_norm, Ipopt::Number regularization_size,
                             Ipopt::Number alpha_du, Ipopt::Number alpha_pr, Ipopt::Index ls_trials,
                             const Ipopt::IpoptData* ip_data,
                             Ipopt::IpoptCalculatedQuantities* ip_cq) override;

 private:
  struct AgentLayout {
    int nx = 0, nu = 0, stage = 0, offset = 0, lag = 1;
    int dyn_row = 0, track_row = -1, speed_row = -1;
    int first_track_t = 0;  // lag clamped to [1, T]
  };
  int xidx(int k, int t, int c) const {
    const AgentLayout& L = layout_[k];
    return t == 0 ? -1 : L.offset + (t - 1) * L.stage + L.nu + c;
  }
  int uidx(int k, int t, int c) const { return layout_[k].offset + t * layout_[k].stage + c; }
  // Position of agent k at step t from the flat vector (x0 for t = 0).
  Eigen::Vector2d pos(const double* x, int k, int t) const;
  Eigen::Vector2d other_pos(const double* x, const Other& o, int t) const;
  const TrackFrame& frame(int k, int t) const { return frames_[k * (problem_.T + 1) + t]; }
  void update_frames(const double* x, bool new_x);
  void build_structure();
  void init();                                     // the constructor's work on problem_
  void assign_problem(const OcpProblem& problem);  // problem_ = problem, reusing storage (reset)

  OcpProblem problem_;
  std::vector<AgentLayout> layout_;
  int n_ = 0, m_ = 0, coll_row_ = 0, half_row_ = 0;  // n_: decision variables without the slacks
  std::vector<int> soft_rows_;                       // row of each slack variable n_ + k
  double max_slack_ = 0;
  std::vector<int> jac_rows_, jac_cols_, hess_rows_, hess_cols_;
  std::vector<TrackFrame> frames_;
  std::vector<ProjectionMemo> memos_;  // per frame: the last window scan (a new problem: none)
  bool frames_valid_ = false;
  std::vector<double> scratch_;  // model Jacobian / Hessian values, negated multipliers

  std::vector<double> start_x_, start_zl_, start_zu_, start_lambda_;
  bool start_has_duals_ = false;
  std::vector<double> final_x_, final_zl_, final_zu_, final_lambda_;
  std::optional<std::chrono::steady_clock::time_point> deadline_;

  bool finalized_ = false, deadline_hit_ = false;
  OcpSolution solution_;
  double objective_ = 0;
  OcpKkt kkt_;
  Ipopt::SolverReturn solver_return_ = Ipopt::INTERNAL_ERROR;
  int iterations_ = 0;
  // reset(): agents and obstacles of earlier problems, kept for their storage.
  std::vector<OcpAgent> spare_agents_;
  std::vector<OcpObstacle> spare_obstacles_;
};

}  // namespace rapid::solver::detail
