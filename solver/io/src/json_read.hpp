#pragma once
// Internal to rapid_io: strict reading of one JSON object's fields (the readers of planner and
// tournament options). Each getter records its key as known; finish() reports the first key never
// asked for. The first fault sticks. An absent or null key is left as it was. Messages and the
// order of checks are the daemon's ObjectReader's (server/src/json_in.hpp), whose API codes the
// faults map to.
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "rapid/io/options_json.hpp"

namespace rapid::io::detail {

class StrictObject {
 public:
  StrictObject(const nlohmann::json& object, std::string path) : object_(object), path_(path) {
    if (!object_.is_object())
      fail(JsonFault::invalid_type, "expected an object, got " + kind(object_), path_);
  }

  const std::optional<JsonError>& error() const { return error_; }
  bool ok() const { return !error_; }
  void fail(JsonFault fault, std::string message, std::string field) {
    if (!error_) error_ = JsonError{fault, std::move(message), std::move(field)};
  }
  std::string field(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }

  std::optional<double> number(std::string_view key) {
    const nlohmann::json* v = get(key);
    if (!v) return std::nullopt;
    if (!v->is_number()) return wrong(key, "a number", *v), std::nullopt;
    const double x = v->get<double>();
    if (!std::isfinite(x)) {
      fail(JsonFault::not_finite, "not a finite number", field(key));
      return std::nullopt;
    }
    return x;
  }

  // An int; a float with an integral value is one too.
  std::optional<int> integer(std::string_view key) {
    const nlohmann::json* v = get(key);
    if (!v) return std::nullopt;
    if (v->is_number_integer()) {
      if (v->is_number_unsigned()
              ? v->get<std::uint64_t>() > 2147483647ULL
              : (v->get<std::int64_t>() > 2147483647LL || v->get<std::int64_t>() < -2147483648LL)) {
        fail(JsonFault::out_of_range, "integer out of range", field(key));
        return std::nullopt;
      }
      return static_cast<int>(v->get<std::int64_t>());
    }
    const double x = v->is_number_float() ? v->get<double>() : 0.5;
    if (!v->is_number() || x != std::floor(x)) return wrong(key, "an integer", *v), std::nullopt;
    if (std::abs(x) > 2147483647.0) {
      fail(JsonFault::out_of_range, "integer out of range", field(key));
      return std::nullopt;
    }
    return static_cast<int>(x);
  }

  // A non-negative integer up to 2^64 - 1 (seeds).
  std::optional<std::uint64_t> unsigned64(std::string_view key) {
    const nlohmann::json* v = get(key);
    if (!v) return std::nullopt;
    if (v->is_number_unsigned()) return v->get<std::uint64_t>();
    if (v->is_number_integer()) {
      fail(JsonFault::out_of_range, "expected an integer >= 0", field(key));
      return std::nullopt;
    }
    return wrong(key, "an integer", *v), std::nullopt;
  }

  std::optional<bool> boolean(std::string_view key) {
    const nlohmann::json* v = get(key);
    if (!v) return std::nullopt;
    if (!v->is_boolean()) return wrong(key, "a boolean", *v), std::nullopt;
    return v->get<bool>();
  }

  std::optional<std::string> string(std::string_view key) {
    const nlohmann::json* v = get(key);
    if (!v) return std::nullopt;
    if (!v->is_string()) return wrong(key, "a string", *v), std::nullopt;
    return v->get<std::string>();
  }

  const nlohmann::json* object(std::string_view key) {
    const nlohmann::json* v = get(key);
    if (v && !v->is_object()) return wrong(key, "an object", *v), nullptr;
    return v;
  }

  // A flat array of finite numbers.
  std::optional<std::vector<double>> numbers(std::string_view key) {
    const nlohmann::json* v = get(key);
    if (!v) return std::nullopt;
    if (!v->is_array()) return wrong(key, "an array of numbers", *v), std::nullopt;
    std::vector<double> out;
    for (std::size_t k = 0; k < v->size(); ++k) {
      const nlohmann::json& x = (*v)[k];
      const std::string at = field(key) + "[" + std::to_string(k) + "]";
      if (!x.is_number()) {
        fail(JsonFault::invalid_type, "expected a number, got " + kind(x), at);
        return std::nullopt;
      }
      if (!std::isfinite(x.get<double>())) {
        fail(JsonFault::not_finite, "not a finite number", at);
        return std::nullopt;
      }
      out.push_back(x.get<double>());
    }
    return out;
  }

  void finish() {
    if (error_) return;
    for (auto it = object_.begin(); it != object_.end(); ++it) {
      bool known = false;
      for (const auto& k : known_) known = known || k == it.key();
      if (!known) return fail(JsonFault::unknown_field, "unknown field", field(it.key()));
    }
  }

 private:
  static std::string kind(const nlohmann::json& v) {
    if (v.is_null()) return "null";
    if (v.is_boolean()) return "a boolean";
    if (v.is_number()) return "a number";
    if (v.is_string()) return "a string";
    if (v.is_array()) return "an array";
    return "an object";
  }
  const nlohmann::json* get(std::string_view key) {
    if (error_) return nullptr;
    known_.emplace_back(key);
    if (!object_.is_object()) return nullptr;
    const auto it = object_.find(key);
    return it == object_.end() || it->is_null() ? nullptr : &*it;
  }
  void wrong(std::string_view key, const char* expected, const nlohmann::json& got) {
    fail(JsonFault::invalid_type, std::string("expected ") + expected + ", got " + kind(got),
         field(key));
  }

  const nlohmann::json& object_;
  std::string path_;
  std::vector<std::string> known_;
  std::optional<JsonError> error_;
};

}  // namespace rapid::io::detail
