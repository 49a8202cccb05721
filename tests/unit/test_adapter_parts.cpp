// The adapter's parts: configuration, frames, geofence, state estimation, replay, the sim.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "rapid/adapter/config.hpp"
#include "rapid/adapter/estimator.hpp"
#include "rapid/adapter/geometry.hpp"
#include "rapid/adapter/mocap.hpp"
#include "rapid/adapter/sim.hpp"
#include "testing/fixtures.hpp"

using namespace rapid::adapter;

TEST_CASE("configuration: defaults, agents, unknown fields and bad values") {
  std::string error;
  auto c = parse_config(R"({"daemon": {"port": 9000, "track": "narrow"},
      "agents": [{"id": "cf1", "planner": "rapid"},
                 {"id": "cf2", "planner": "reactive", "v_max": 1.65},
                 {"id": "opp", "controlled": false, "mocap_frame": "cf9"}],
      "frame": {"theta_deg": 90, "tx": 1, "ty": 2}})",
                        &error);
  REQUIRE_MESSAGE(c, error);
  CHECK(c->port == 9000);
  CHECK(c->rate_hz == 10);  // the paper's dt
  CHECK(c->agents[0].mocap_frame == "cf1");
  CHECK(c->agents[2].mocap_frame == "cf9");
  CHECK(c->controlled_ids() == std::vector<std::string>{"cf1", "cf2"});
  CHECK(c->frame.theta == doctest::Approx(M_PI / 2));

  CHECK_FALSE(parse_config(R"({"agents": [{"id": "cf1"}], "rate": 20})", &error));
  CHECK(error.find("rate: unknown field") != std::string::npos);
  CHECK_FALSE(parse_config(R"({"agents": [{"id": "cf1", "planner": "mpc"}]})", &error));
  CHECK(error.find("agents[0].planner") != std::string::npos);
  CHECK_FALSE(parse_config(R"({"agents": [{"id": "cf1", "controlled": false}]})", &error));
  CHECK(error.find("none is controlled") != std::string::npos);
  CHECK_FALSE(
      parse_config(R"({"agents": [{"id": "cf1"}], "safety": {"mocap_land_s": 0.1}})", &error));
  CHECK_FALSE(parse_config(R"({"agents": [{"id": "cf1"}], "daemon": {"port": "x"}})", &error));
  CHECK(error.find("daemon.port: wrong type") != std::string::npos);
  CHECK_FALSE(parse_config("not json", &error));
}

TEST_CASE("the 2D transform maps mocap to track and back") {
  FrameConfig f;
  f.theta = 0.7;
  f.tx = 1.5;
  f.ty = -2.0;
  Transform2D t(f);
  const Vec3 m{0.3, 4.0, 1.1};
  const Vec3 k = t.to_track(m);
  const Vec3 back = t.to_mocap(k);
  CHECK(back.x == doctest::Approx(m.x));
  CHECK(back.y == doctest::Approx(m.y));
  CHECK(k.z == m.z);
  CHECK(t.yaw_to_mocap(t.yaw_to_track(0.2)) == doctest::Approx(0.2));
  const Vec3 o = t.to_track({0, 0, 0});
  CHECK(o.x == doctest::Approx(1.5));
  CHECK(o.y == doctest::Approx(-2.0));
}

TEST_CASE("geofence: inside stays, outside is pulled onto the edge plus the margin") {
  auto tr = testing::straight_track();
  Geofence g(tr.centerline, tr.w_left, tr.w_right, 0.3, 0.2, 1.5);
  bool clamped = true;
  auto p = g.clamp({5, 0.5, 0.5}, &clamped);
  CHECK_FALSE(clamped);
  CHECK(p.y == 0.5);
  p = g.clamp({5, -3, 0.5}, &clamped);
  CHECK(clamped);
  CHECK(p.y == doctest::Approx(-1.3).epsilon(1e-3));
  p = g.clamp({5, 0, 3.0}, &clamped);
  CHECK(clamped);
  CHECK(p.z == 1.5);
  p = g.clamp({NAN, 0, 0.5}, &clamped);
  CHECK(clamped);
  CHECK(std::isfinite(p.x));
  CHECK_FALSE(g.contains({25, 0, 0.5}));  // beyond the end of an open track
}

TEST_CASE("state estimation: filtered finite-difference velocity, heading from velocity") {
  AgentEstimator e(true, 0.05);
  for (int i = 0; i <= 50; ++i) {
    Pose p;
    p.stamp = 0.01 * i;
    p.x = 1.0 * p.stamp;  // 1 m/s along +y after a quarter turn? no: along x, then y below
    p.y = 0.5 * p.stamp;
    p.z = 0.5;
    p.yaw = 2.0;  // ignored: heading from velocity
    e.update(p);
  }
  CHECK(e.vx() == doctest::Approx(1.0).epsilon(1e-6));
  CHECK(e.vy() == doctest::Approx(0.5).epsilon(1e-6));
  CHECK(e.heading() == doctest::Approx(std::atan2(0.5, 1.0)));
  auto q = e.state("quadrotor");
  REQUIRE(q.size() == 6);
  CHECK(q[2] == 0.5);
  auto d = e.state("dubins");
  REQUIRE(d.size() == 4);
  CHECK(d[2] == doctest::Approx(std::hypot(1.0, 0.5)));

  AgentEstimator from_pose(false, 0.1);
  Pose p;
  p.yaw = 3.1;
  from_pose.update(p);
  p.stamp = 0.01;
  p.yaw = -3.1;  // across the cut: unwrapped
  from_pose.update(p);
  CHECK(from_pose.heading() == doctest::Approx(-3.1 + 2 * M_PI));
  p.stamp = 0.005;  // out of order: ignored
  p.x = 10;
  from_pose.update(p);
  CHECK(from_pose.pose().x == 0);
}

TEST_CASE("replay source: rows delivered at their recorded times") {
  const std::string path = "/tmp/rapid_adapter_replay_test.csv";
  {
    std::ofstream out(path);
    out << "t,frame,x,y,z,yaw\n100.0,cf1,1,2,0.5,0\n100.1,cf2,3,4,0.5,0\n100.5,cf1,1.1,2,0.5,0\n";
  }
  std::string error;
  auto src = ReplaySource::open(path, &error);
  REQUIRE_MESSAGE(src, error);
  std::vector<Pose> got;
  src->poll(10.0, &got);
  CHECK(got.size() == 1);
  src->poll(10.2, &got);
  CHECK(got.size() == 2);
  CHECK(got[1].frame == "cf2");
  CHECK(got[1].stamp == doctest::Approx(100.1));
  src->poll(11.0, &got);
  CHECK(got.size() == 3);
  CHECK(src->finished());
  {
    std::ofstream out(path);
    out << "1.0,cf1,1,2\n";
  }
  CHECK_FALSE(ReplaySource::open(path, &error));
  CHECK(error.find(":1:") != std::string::npos);
  std::remove(path.c_str());
}

TEST_CASE("sim: first-order lag, latency, dropout") {
  rapid::sim::PlantConfig sc;
  sc.lag_tau_s = 0.1;
  sc.noise_std_m = 0;
  sc.latency_s = 0.05;
  rapid::sim::Plant w(sc);
  w.add_drone("cf1", 0, 0, 0);
  SimSink sink(&w);
  SimSource src(&w);
  std::vector<Pose> poses;
  src.poll(0.0, &poses);
  sink.send("cf1", {1, 0, 0.5, 0});
  src.poll(0.1, &poses);
  // After one time constant: 63 % of the way.
  CHECK(w.drones().at("cf1").x == doctest::Approx(1 - std::exp(-1.0)).epsilon(1e-2));
  REQUIRE(poses.size() == 2);
  CHECK(poses.back().stamp == doctest::Approx(0.05).epsilon(0.2));  // latency
  CHECK(poses.back().x < w.drones().at("cf1").x);

  sc.dropout = 1.0;
  rapid::sim::Plant dropped(sc);
  dropped.add_drone("cf1", 0, 0, 0);
  SimSource dsrc(&dropped);
  poses.clear();
  for (int i = 0; i < 10; ++i) dsrc.poll(0.1 * i, &poses);
  CHECK(poses.empty());
}
