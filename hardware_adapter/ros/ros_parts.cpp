#include "ros_parts.hpp"

#include <cmath>
#include <map>

#include <ros/ros.h>
#include <spdlog/spdlog.h>
#include <std_srvs/Empty.h>
#include <tf2_msgs/TFMessage.h>

#include "crazyswarm_msgs.hpp"

namespace rapid::adapter::ros_io {

namespace {
std::string strip(const std::string& frame) {
  return !frame.empty() && frame[0] == '/' ? frame.substr(1) : frame;
}
}  // namespace

void init(int argc, char** argv, const std::string& node_name, bool anonymous) {
  ros::init(
      argc, argv, node_name,
      ros::init_options::NoSigintHandler | (anonymous ? ros::init_options::AnonymousName : 0));
}

bool master_up() {
  return ros::master::check();
}

struct RosTfSource::Impl {
  std::string world;
  std::mutex mutex;
  std::vector<Pose> pending;
  std::unique_ptr<ros::NodeHandle> nh;
  ros::Subscriber sub;
  std::unique_ptr<ros::AsyncSpinner> spinner;

  void on_tf(const tf2_msgs::TFMessage::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex);
    for (const auto& t : msg->transforms) {
      if (strip(t.header.frame_id) != world) continue;
      Pose p;
      p.frame = strip(t.child_frame_id);
      p.stamp = t.header.stamp.toSec();
      p.x = t.transform.translation.x;
      p.y = t.transform.translation.y;
      p.z = t.transform.translation.z;
      const auto& q = t.transform.rotation;
      p.roll = std::atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x * q.x + q.y * q.y));
      p.pitch = std::asin(std::clamp(2 * (q.w * q.y - q.z * q.x), -1.0, 1.0));
      p.yaw = std::atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z));
      pending.push_back(p);
    }
    // A stalled adapter must not grow without bound: the newest poses are the ones that count.
    if (pending.size() > 10000) pending.erase(pending.begin(), pending.end() - 1000);
  }
};

RosTfSource::RosTfSource(std::string world_frame) : impl_(std::make_unique<Impl>()) {
  impl_->world = strip(world_frame);
  impl_->nh = std::make_unique<ros::NodeHandle>();
  impl_->sub = impl_->nh->subscribe("/tf", 100, &Impl::on_tf, impl_.get(),
                                    ros::TransportHints().tcpNoDelay());
  impl_->spinner = std::make_unique<ros::AsyncSpinner>(1);
  impl_->spinner->start();
}

RosTfSource::~RosTfSource() {
  if (impl_->spinner) impl_->spinner->stop();
}

void RosTfSource::poll(double, std::vector<Pose>* out) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  out->insert(out->end(), impl_->pending.begin(), impl_->pending.end());
  impl_->pending.clear();
}

struct CrazyswarmSink::Impl {
  std::unique_ptr<ros::NodeHandle> nh;
  struct Drone {
    ros::Publisher cmd;
    ros::ServiceClient takeoff, land, notify_stop;
    std::uint32_t seq = 0;
  };
  std::map<std::string, Drone> drones;
  ros::ServiceClient emergency;
  double timeout = 2.0;
};

CrazyswarmSink::CrazyswarmSink(const std::vector<std::string>& frames, double service_timeout_s)
    : impl_(std::make_unique<Impl>()) {
  impl_->nh = std::make_unique<ros::NodeHandle>();
  impl_->timeout = service_timeout_s;
  for (const auto& f : frames) {
    auto& d = impl_->drones[f];
    const std::string ns = "/" + f + "/";
    d.cmd = impl_->nh->advertise<crazyswarm::Position>(ns + "cmd_position", 1);
    d.takeoff = impl_->nh->serviceClient<crazyswarm::Takeoff>(ns + "takeoff");
    d.land = impl_->nh->serviceClient<crazyswarm::Land>(ns + "land");
    d.notify_stop =
        impl_->nh->serviceClient<crazyswarm::NotifySetpointsStop>(ns + "notify_setpoints_stop");
  }
  impl_->emergency = impl_->nh->serviceClient<std_srvs::Empty>("/emergency");
}

CrazyswarmSink::~CrazyswarmSink() = default;

bool CrazyswarmSink::takeoff(const std::vector<std::string>& frames, double height,
                             double duration) {
  bool ok = true;
  for (const auto& f : frames) {
    auto it = impl_->drones.find(f);
    if (it == impl_->drones.end()) return false;
    if (!it->second.takeoff.waitForExistence(ros::Duration(impl_->timeout))) {
      spdlog::error("/{}/takeoff: no such service", f);
      ok = false;
      continue;
    }
    crazyswarm::Takeoff srv;
    srv.request.groupMask = 0;
    srv.request.height = static_cast<float>(height);
    srv.request.duration = ros::Duration(duration);
    if (!it->second.takeoff.call(srv)) {
      spdlog::error("/{}/takeoff: the call failed", f);
      ok = false;
    }
  }
  return ok;
}

void CrazyswarmSink::send(const std::string& frame, const Waypoint& w) {
  auto it = impl_->drones.find(frame);
  if (it == impl_->drones.end()) return;
  crazyswarm::Position msg;
  msg.header.seq = it->second.seq++;
  msg.header.stamp = ros::Time::now();
  msg.header.frame_id = "/world";
  msg.x = static_cast<float>(w.x);
  msg.y = static_cast<float>(w.y);
  msg.z = static_cast<float>(w.z);
  msg.yaw = static_cast<float>(w.yaw_deg);
  it->second.cmd.publish(msg);
}

bool CrazyswarmSink::land(const std::vector<std::string>& frames, double duration) {
  bool ok = true;
  for (const auto& f : frames) {
    auto it = impl_->drones.find(f);
    if (it == impl_->drones.end()) return false;
    // The firmware ignores high-level commands while streamed setpoints are active.
    crazyswarm::NotifySetpointsStop stop;
    stop.request.groupMask = 0;
    stop.request.remainValidMillisecs = 100;
    if (!it->second.notify_stop.call(stop)) {
      spdlog::error("/{}/notify_setpoints_stop: the call failed", f);
      ok = false;
    }
    crazyswarm::Land srv;
    srv.request.groupMask = 0;
    srv.request.height = 0.0f;
    srv.request.duration = ros::Duration(duration);
    if (!it->second.land.call(srv)) {
      spdlog::error("/{}/land: the call failed", f);
      ok = false;
    }
  }
  return ok;
}

void CrazyswarmSink::emergency() {
  std_srvs::Empty srv;
  if (!impl_->emergency.call(srv)) spdlog::critical("/emergency: the call failed");
}

bool call_emergency(double timeout_s) {
  ros::NodeHandle nh;
  auto client = nh.serviceClient<std_srvs::Empty>("/emergency");
  if (!client.waitForExistence(ros::Duration(timeout_s))) return false;
  std_srvs::Empty srv;
  return client.call(srv);
}

}  // namespace rapid::adapter::ros_io
