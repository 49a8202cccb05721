#pragma once
// Crazyswarm's message and services written by hand for roscpp (no catkin, no gencpp), with the
// md5 sums crazyswarm_server checks:
//   crazyswarm/Position             Header header, float32 x, y, z, yaw (yaw in degrees)
//   crazyswarm/Takeoff, Land        uint8 groupMask, float32 height, duration duration
//   crazyswarm/NotifySetpointsStop  uint8 groupMask, uint32 remainValidMillisecs
// Every service's response is empty, so a request's md5 is its service's md5.
#include <cstdint>

#include <ros/duration.h>
#include <ros/message_traits.h>
#include <ros/serialization.h>
#include <ros/service_traits.h>
#include <std_msgs/Header.h>
#include <boost/shared_ptr.hpp>

namespace crazyswarm {

struct Position {
  std_msgs::Header header;
  float x = 0, y = 0, z = 0, yaw = 0;
  using Ptr = boost::shared_ptr<Position>;
  using ConstPtr = boost::shared_ptr<const Position>;
};

struct TakeoffRequest {
  std::uint8_t groupMask = 0;
  float height = 0;
  ros::Duration duration;
};
struct LandRequest {
  std::uint8_t groupMask = 0;
  float height = 0;
  ros::Duration duration;
};
struct NotifySetpointsStopRequest {
  std::uint8_t groupMask = 0;
  std::uint32_t remainValidMillisecs = 0;
};
struct EmptyResponse {};
struct TakeoffResponse : EmptyResponse {};
struct LandResponse : EmptyResponse {};
struct NotifySetpointsStopResponse : EmptyResponse {};

struct Takeoff {
  using Request = TakeoffRequest;
  using Response = TakeoffResponse;
  Request request;
  Response response;
};
struct Land {
  using Request = LandRequest;
  using Response = LandResponse;
  Request request;
  Response response;
};
struct NotifySetpointsStop {
  using Request = NotifySetpointsStopRequest;
  using Response = NotifySetpointsStopResponse;
  Request request;
  Response response;
};

}  // namespace crazyswarm

#define RAPID_CS_MSG_TRAITS(T, NAME, MD5, HI, LO, DEF)     \
  namespace ros::message_traits {                          \
  template <>                                              \
  struct MD5Sum<T> {                                       \
    static const char* value() { return MD5; }             \
    static const char* value(const T&) { return value(); } \
    static const std::uint64_t static_value1 = HI;         \
    static const std::uint64_t static_value2 = LO;         \
  };                                                       \
  template <>                                              \
  struct DataType<T> {                                     \
    static const char* value() { return NAME; }            \
    static const char* value(const T&) { return value(); } \
  };                                                       \
  template <>                                              \
  struct Definition<T> {                                   \
    static const char* value() { return DEF; }             \
    static const char* value(const T&) { return value(); } \
  };                                                       \
  }

#define RAPID_CS_SRV_TRAITS(T, NAME, MD5)                  \
  namespace ros::service_traits {                          \
  template <>                                              \
  struct MD5Sum<T> {                                       \
    static const char* value() { return MD5; }             \
    static const char* value(const T&) { return value(); } \
  };                                                       \
  template <>                                              \
  struct DataType<T> {                                     \
    static const char* value() { return NAME; }            \
    static const char* value(const T&) { return value(); } \
  };                                                       \
  }

#define RAPID_CS_TAKEOFF_DEF "uint8 groupMask\nfloat32 height\nduration duration\n"

RAPID_CS_MSG_TRAITS(crazyswarm::Position, "crazyswarm/Position", "fb9bb23ad995963ed72488318d105adf",
                    0xfb9bb23ad995963eULL, 0xd72488318d105adfULL,
                    "Header header\nfloat32 x\nfloat32 y\nfloat32 z\nfloat32 yaw\n\n"
                    "=========================================================================="
                    "======\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n")
RAPID_CS_MSG_TRAITS(crazyswarm::TakeoffRequest, "crazyswarm/TakeoffRequest",
                    "b665b6c83a196e4774268cc26329b159", 0xb665b6c83a196e47ULL,
                    0x74268cc26329b159ULL, RAPID_CS_TAKEOFF_DEF)
RAPID_CS_MSG_TRAITS(crazyswarm::LandRequest, "crazyswarm/LandRequest",
                    "b665b6c83a196e4774268cc26329b159", 0xb665b6c83a196e47ULL,
                    0x74268cc26329b159ULL, RAPID_CS_TAKEOFF_DEF)
RAPID_CS_MSG_TRAITS(crazyswarm::NotifySetpointsStopRequest, "crazyswarm/NotifySetpointsStopRequest",
                    "5e1e40fcf516d3883bc228627d3e1e43", 0x5e1e40fcf516d388ULL,
                    0x3bc228627d3e1e43ULL, "uint8 groupMask\nuint32 remainValidMillisecs\n")
RAPID_CS_MSG_TRAITS(crazyswarm::TakeoffResponse, "crazyswarm/TakeoffResponse",
                    "d41d8cd98f00b204e9800998ecf8427e", 0xd41d8cd98f00b204ULL,
                    0xe9800998ecf8427eULL, "")
RAPID_CS_MSG_TRAITS(crazyswarm::LandResponse, "crazyswarm/LandResponse",
                    "d41d8cd98f00b204e9800998ecf8427e", 0xd41d8cd98f00b204ULL,
                    0xe9800998ecf8427eULL, "")
RAPID_CS_MSG_TRAITS(crazyswarm::NotifySetpointsStopResponse,
                    "crazyswarm/NotifySetpointsStopResponse", "d41d8cd98f00b204e9800998ecf8427e",
                    0xd41d8cd98f00b204ULL, 0xe9800998ecf8427eULL, "")

RAPID_CS_SRV_TRAITS(crazyswarm::Takeoff, "crazyswarm/Takeoff", "b665b6c83a196e4774268cc26329b159")
RAPID_CS_SRV_TRAITS(crazyswarm::TakeoffRequest, "crazyswarm/Takeoff",
                    "b665b6c83a196e4774268cc26329b159")
RAPID_CS_SRV_TRAITS(crazyswarm::TakeoffResponse, "crazyswarm/Takeoff",
                    "b665b6c83a196e4774268cc26329b159")
RAPID_CS_SRV_TRAITS(crazyswarm::Land, "crazyswarm/Land", "b665b6c83a196e4774268cc26329b159")
RAPID_CS_SRV_TRAITS(crazyswarm::LandRequest, "crazyswarm/Land", "b665b6c83a196e4774268cc26329b159")
RAPID_CS_SRV_TRAITS(crazyswarm::LandResponse, "crazyswarm/Land", "b665b6c83a196e4774268cc26329b159")
RAPID_CS_SRV_TRAITS(crazyswarm::NotifySetpointsStop, "crazyswarm/NotifySetpointsStop",
                    "5e1e40fcf516d3883bc228627d3e1e43")
RAPID_CS_SRV_TRAITS(crazyswarm::NotifySetpointsStopRequest, "crazyswarm/NotifySetpointsStop",
                    "5e1e40fcf516d3883bc228627d3e1e43")
RAPID_CS_SRV_TRAITS(crazyswarm::NotifySetpointsStopResponse, "crazyswarm/NotifySetpointsStop",
                    "5e1e40fcf516d3883bc228627d3e1e43")

namespace ros::serialization {

template <>
struct Serializer<crazyswarm::Position> {
  template <typename Stream, typename T>
  inline static void allInOne(Stream& s, T m) {
    s.next(m.header);
    s.next(m.x);
    s.next(m.y);
    s.next(m.z);
    s.next(m.yaw);
  }
  ROS_DECLARE_ALLINONE_SERIALIZER
};

template <>
struct Serializer<crazyswarm::TakeoffRequest> {
  template <typename Stream, typename T>
  inline static void allInOne(Stream& s, T m) {
    s.next(m.groupMask);
    s.next(m.height);
    s.next(m.duration);
  }
  ROS_DECLARE_ALLINONE_SERIALIZER
};

template <>
struct Serializer<crazyswarm::LandRequest> {
  template <typename Stream, typename T>
  inline static void allInOne(Stream& s, T m) {
    s.next(m.groupMask);
    s.next(m.height);
    s.next(m.duration);
  }
  ROS_DECLARE_ALLINONE_SERIALIZER
};

template <>
struct Serializer<crazyswarm::NotifySetpointsStopRequest> {
  template <typename Stream, typename T>
  inline static void allInOne(Stream& s, T m) {
    s.next(m.groupMask);
    s.next(m.remainValidMillisecs);
  }
  ROS_DECLARE_ALLINONE_SERIALIZER
};

#define RAPID_CS_EMPTY_SERIALIZER(T)           \
  template <>                                  \
  struct Serializer<T> {                       \
    template <typename Stream, typename M>     \
    inline static void allInOne(Stream&, M) {} \
    ROS_DECLARE_ALLINONE_SERIALIZER            \
  };
RAPID_CS_EMPTY_SERIALIZER(crazyswarm::TakeoffResponse)
RAPID_CS_EMPTY_SERIALIZER(crazyswarm::LandResponse)
RAPID_CS_EMPTY_SERIALIZER(crazyswarm::NotifySetpointsStopResponse)

}  // namespace ros::serialization
