// The real-time properties of our interior-point solver (issue 14, docs/solver_ipm.md "Real time"):
// no heap allocation inside ipm_solve once the workspace has seen the largest sizes (also while
// agents and collision pairs come and go between solves), no shared mutable state (threads with
// their own workspaces give the answers of the same solves run alone; this binary also runs under
// ThreadSanitizer: preset tsan, scripts/test_tsan.sh), and the wall deadline.
//
// Allocations are counted by replacing malloc and friends in this binary (operator new and Eigen
// both end in malloc), per thread, while a thread-local flag is set. Under a sanitizer (which
// replaces malloc itself) the counter is off and the allocation test says so and passes nothing.
#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>
#include <thread>
#include <tuple>

#include "ipm/ipm_solver.hpp"
#include "kkt_error.hpp"
#include "ocp_corpus.hpp"

using namespace rapid::solver::detail;
namespace io = rapid::io;

#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
#define RAPID_COUNT_ALLOCATIONS 0
#else
#define RAPID_COUNT_ALLOCATIONS 1
#endif

namespace {
thread_local long t_allocations = 0;
thread_local bool t_counting = false;
inline void count() {
  if (t_counting) ++t_allocations;
}
}  // namespace

#if RAPID_COUNT_ALLOCATIONS
// glibc's own allocator under its exported names; every allocation entry point is counted.
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);

void* malloc(std::size_t n) {
  count();
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t s) {
  count();
  return __libc_calloc(n, s);
}
void* realloc(void* p, std::size_t n) {
  count();
  return __libc_realloc(p, n);
}
void* memalign(std::size_t a, std::size_t n) {
  count();
  return __libc_memalign(a, n);
}
void* aligned_alloc(std::size_t a, std::size_t n) {
  count();
  return __libc_memalign(a, n);
}
int posix_memalign(void** p, std::size_t a, std::size_t n) {
  count();
  *p = __libc_memalign(a, n);
  return *p == nullptr && n > 0 ? ENOMEM : 0;
}
void free(void* p) {
  __libc_free(p);
}
}
#endif

namespace {

const std::string kCorpus = RAPID_CORPUS_DIR;

IpmStart start_of(const io::CorpusEntry& e) {
  return {e.start.x, e.start.z_l, e.start.z_u, e.start.lambda, e.has_duals, e.warm};
}

IpmOptions options_of(const io::CorpusEntry& e) {
  IpmOptions o;
  o.max_iterations = e.max_iterations;
  return o;
}

// Bit for bit: status, iterations, objective, the point.
bool same(const IpmResult& a, const IpmResult& b) {
  auto bits = [](const std::vector<double>& u, const std::vector<double>& v) {
    return u.size() == v.size() && std::memcmp(u.data(), v.data(), u.size() * sizeof(double)) == 0;
  };
  return a.status == b.status && a.iterations == b.iterations &&
         std::memcmp(&a.objective, &b.objective, sizeof(double)) == 0 &&
         bits(a.point.x, b.point.x) && bits(a.point.z_l, b.point.z_l) &&
         bits(a.point.z_u, b.point.z_u) && bits(a.point.lambda, b.point.lambda) &&
         a.trace.size() == b.trace.size();
}

// Problems of many shapes: per corpus file, the entries whose (agents, models, obstacles,
// collisions, half-planes, pair costs, soft rows, T) differ from the ones picked before, up to
// `per_file` each.
std::vector<const io::CorpusEntry*> varied(const io::Corpus& c, int per_file) {
  std::vector<const io::CorpusEntry*> out;
  std::map<std::string, int> taken;
  std::vector<std::vector<int>> shapes;
  for (const auto& e : c.entries) {
    const OcpProblem& p = e.problem;
    const std::string file = e.id.substr(0, e.id.find('/'));
    if (taken[file] >= per_file) continue;
    std::vector<int> s = {p.T,
                          static_cast<int>(p.agents.size()),
                          static_cast<int>(p.obstacles.size()),
                          static_cast<int>(p.collisions.size()),
                          static_cast<int>(p.half_planes.size()),
                          static_cast<int>(p.pair_costs.size()),
                          static_cast<int>(p.linear_costs.size())};
    for (const auto& a : p.agents) s.push_back(a.model->nx() * 10 + a.soft_track);
    for (const auto& q : p.collisions) s.push_back(q.soft);
    if (std::find(shapes.begin(), shapes.end(), s) != shapes.end()) continue;
    shapes.push_back(s);
    ++taken[file];
    out.push_back(&e);
  }
  return out;
}

int size_of(const io::CorpusEntry& e) {
  return static_cast<int>(e.start.x.size() + e.start.lambda.size());
}

}  // namespace

TEST_CASE("ipm: no allocation inside ipm_solve once the largest sizes were seen") {
  if (!RAPID_COUNT_ALLOCATIONS) {
    MESSAGE("built with a sanitizer: allocations are not counted here");
    return;
  }
  auto corpus = io::load_corpus(kCorpus, 3);
  REQUIRE(corpus);
  std::vector<const io::CorpusEntry*> set = varied(*corpus, 6);
  REQUIRE(set.size() >= 40);
  // The counter works: a vector of this test allocates.
  t_allocations = 0;
  t_counting = true;
  {
    std::vector<double> v(10);
    v[0] = 1;
  }
  t_counting = false;
  REQUIRE(t_allocations >= 1);

  int lo = 1 << 30, hi = 0, agents_lo = 100, agents_hi = 0, coll_hi = 0;
  for (const auto* e : set) {
    lo = std::min(lo, size_of(*e));
    hi = std::max(hi, size_of(*e));
    agents_lo = std::min<int>(agents_lo, e->problem.agents.size());
    agents_hi = std::max<int>(agents_hi, e->problem.agents.size());
    coll_hi = std::max<int>(coll_hi, e->problem.collisions.size());
  }
  MESSAGE(set.size() << " problems, n + m from " << lo << " to " << hi << ", " << agents_lo
                     << " to " << agents_hi << " agents, up to " << coll_hi << " collision rows");
  CHECK(agents_hi >= 10);
  CHECK(coll_hi >= 2);

  std::vector<IpmStart> starts;
  std::vector<IpmOptions> opts;
  for (const auto* e : set) {
    starts.push_back(start_of(*e));
    opts.push_back(options_of(*e));
  }
  IpmWorkspace ws;
  IpmResult result;
  // Warm-up: every problem once (the high-water mark of every buffer), the results kept.
  std::vector<IpmResult> first(set.size());
  for (size_t i = 0; i < set.size(); ++i) {
    ipm_solve(set[i]->problem, starts[i], opts[i], ws, result);
    first[i] = result;
  }
  // Then small and large alternately (agents, collision rows and T change at every solve), twice:
  // no allocation in any solve, and the same answers as in the warm-up.
  std::vector<size_t> order(set.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return size_of(*set[a]) < size_of(*set[b]); });
  std::vector<size_t> zigzag;
  for (size_t a = 0, b = order.size(); a < b;) {
    zigzag.push_back(order[a++]);
    if (a < b) zigzag.push_back(order[--b]);
  }
  int solves = 0, with_allocations = 0;
  long allocations = 0;
  for (int pass = 0; pass < 2; ++pass) {
    for (size_t i : zigzag) {
      t_allocations = 0;
      t_counting = true;
      ipm_solve(set[i]->problem, starts[i], opts[i], ws, result);
      t_counting = false;
      ++solves;
      allocations += t_allocations;
      with_allocations += t_allocations > 0;
      CAPTURE(set[i]->id);
      CHECK(t_allocations == 0);
      CHECK(same(result, first[i]));
    }
    std::reverse(zigzag.begin(), zigzag.end());
  }
  MESSAGE(solves << " solves after the warm-up: " << with_allocations << " allocated ("
                 << allocations << " allocations)");
}

TEST_CASE("ipm: a workspace moved keeps its storage; the one moved from still solves") {
  auto corpus = io::load_corpus(kCorpus, 7);
  REQUIRE(corpus);
  std::vector<const io::CorpusEntry*> set = varied(*corpus, 1);
  REQUIRE(set.size() >= 8);
  std::vector<IpmResult> alone(set.size());
  IpmWorkspace a;
  for (size_t i = 0; i < set.size(); ++i)
    ipm_solve(set[i]->problem, start_of(*set[i]), options_of(*set[i]), a, alone[i]);
  IpmWorkspace b(std::move(a));
  IpmWorkspace c;
  c = std::move(b);
  IpmResult r;  // its own high-water mark first (through another workspace)
  {
    IpmWorkspace other;
    for (size_t i = 0; i < set.size(); ++i)
      ipm_solve(set[i]->problem, start_of(*set[i]), options_of(*set[i]), other, r);
  }
  long allocations = 0;
  for (size_t i = set.size(); i-- > 0;) {
    const IpmStart start = start_of(*set[i]);
    const IpmOptions opt = options_of(*set[i]);
    t_allocations = 0;
    t_counting = true;
    ipm_solve(set[i]->problem, start, opt, c, r);
    t_counting = false;
    allocations += t_allocations;
    CAPTURE(set[i]->id);
    CHECK(same(r, alone[i]));
    ipm_solve(set[i]->problem, start, opt, a, r);  // moved from: binds its buffers again
    CHECK(same(r, alone[i]));
  }
  if (RAPID_COUNT_ALLOCATIONS) CHECK(allocations == 0);
}

TEST_CASE("ipm: solves on several threads at once give the answers of the same solves alone") {
  auto corpus = io::load_corpus(kCorpus, 7);
  REQUIRE(corpus);
  std::vector<const io::CorpusEntry*> set = varied(*corpus, 2);
  REQUIRE(set.size() >= 16);
  // Alone, one thread, a fresh workspace each.
  std::vector<IpmResult> alone(set.size());
  for (size_t i = 0; i < set.size(); ++i) {
    IpmWorkspace ws;
    ipm_solve(set[i]->problem, start_of(*set[i]), options_of(*set[i]), ws, alone[i]);
  }
  // Four threads, each its own workspace and its own order through all of them, twice.
  constexpr int kThreads = 4;
  std::vector<std::vector<IpmResult>> got(kThreads, std::vector<IpmResult>(set.size()));
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < kThreads; ++k)
    threads.emplace_back([&, k] {
      IpmWorkspace ws;
      IpmResult r;
      ++ready;
      while (ready.load() < kThreads) std::this_thread::yield();  // start together
      for (int pass = 0; pass < 2; ++pass)
        for (size_t j = 0; j < set.size(); ++j) {
          const size_t n = set.size(), shift = 3 * k + 5 * pass;  // a rotation, reversed on odd k
          const size_t i = (k % 2 == 0 ? j + shift : n - 1 - j + shift) % n;
          ipm_solve(set[i]->problem, start_of(*set[i]), options_of(*set[i]), ws, r);
          if (pass == 0)
            got[k][i] = r;
          else if (!same(r, got[k][i]))
            got[k][i].iterations = -1;  // differs from its own first pass
        }
    });
  for (auto& t : threads) t.join();
  int converged = 0;
  for (size_t i = 0; i < set.size(); ++i) {
    CAPTURE(set[i]->id);
    converged += alone[i].status == IpmStatus::converged;
    for (int k = 0; k < kThreads; ++k) CHECK(same(got[k][i], alone[i]));
  }
  MESSAGE(set.size() << " problems on " << kThreads << " threads, " << converged << " converged");
  CHECK(converged >= static_cast<int>(set.size()) / 2);
}

TEST_CASE("ipm: a deadline already past stops with time_limit at a usable point") {
  auto corpus = io::load_corpus(kCorpus, 50);
  REQUIRE(corpus);
  int checked = 0;
  for (const auto& e : corpus->entries) {
    IpmWorkspace ws;
    IpmOptions opt = options_of(e);
    IpmResult free_run;
    ipm_solve(e.problem, start_of(e), opt, ws, free_run);
    if (free_run.iterations < 2) continue;  // a start that converges at once says nothing
    CAPTURE(e.id);
    opt.deadline = std::chrono::steady_clock::now() - std::chrono::milliseconds(1);
    IpmResult r;
    ipm_solve(e.problem, start_of(e), opt, ws, r);
    CHECK(r.status == IpmStatus::time_limit);
    CHECK(r.iterations == 0);
    CHECK(r.trace.size() == 1);
    // Usable: the start pushed inside its bounds, every multiplier finite, the judge can measure
    // it, and it is the point the free run started from.
    REQUIRE(r.point.x.size() == e.start.x.size());
    REQUIRE(r.point.lambda.size() == e.start.lambda.size());
    bool finite = std::isfinite(r.objective);
    for (double v : r.point.x) finite = finite && std::isfinite(v);
    for (double v : r.point.z_l) finite = finite && std::isfinite(v) && v >= 0;
    for (double v : r.point.z_u) finite = finite && std::isfinite(v) && v >= 0;
    for (double v : r.point.lambda) finite = finite && std::isfinite(v);
    CHECK(finite);
    CHECK(std::isfinite(kkt_error(e.problem, r.point).value));
    CHECK(r.objective == free_run.trace.front().objective);
    // A deadline far ahead changes nothing.
    opt.deadline = std::chrono::steady_clock::now() + std::chrono::hours(1);
    ipm_solve(e.problem, start_of(e), opt, ws, r);
    CHECK(same(r, free_run));
    if (++checked == 12) break;
  }
  CHECK(checked == 12);
}
