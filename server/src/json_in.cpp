#include "json_in.hpp"

#include <algorithm>
#include <cmath>

namespace rapid::server {

namespace {

// Bracket depth outside strings: nlohmann's parser recurses, so depth is bounded before parsing.
bool too_deep(std::string_view text) {
  int depth = 0;
  bool in_string = false;
  for (std::size_t k = 0; k < text.size(); ++k) {
    const char c = text[k];
    if (in_string) {
      if (c == '\\') {
        ++k;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) return true;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return false;
}

// The first non-finite number in a parsed document (1e400 parses to infinity), with its path.
std::optional<std::string> non_finite_path(const Json& value, const std::string& path) {
  if (value.is_number_float()) {
    if (!std::isfinite(value.get<double>())) return path;
    return std::nullopt;
  }
  if (value.is_array()) {
    for (std::size_t k = 0; k < value.size(); ++k) {
      if (auto p = non_finite_path(value[k], path + "[" + std::to_string(k) + "]")) return p;
    }
  } else if (value.is_object()) {
    for (auto it = value.begin(); it != value.end(); ++it) {
      if (auto p = non_finite_path(*it, path.empty() ? it.key() : path + "." + it.key())) return p;
    }
  }
  return std::nullopt;
}

// A SAX pass that stops at the number that overflowed, knowing where it was.
class OverflowPath : public nlohmann::json_sax<Json> {
 public:
  std::string path() const { return path_; }
  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t) override { return value(); }
  bool number_unsigned(number_unsigned_t) override { return value(); }
  bool number_float(number_float_t, const string_t&) override { return value(); }
  bool string(string_t&) override { return value(); }
  bool binary(binary_t&) override { return value(); }
  bool start_object(std::size_t) override {
    value();
    stack_.push_back({true, -1, ""});
    return true;
  }
  bool key(string_t& k) override {
    stack_.back().key = k;
    return true;
  }
  bool end_object() override {
    stack_.pop_back();
    return true;
  }
  bool start_array(std::size_t) override {
    value();
    stack_.push_back({false, -1, ""});
    return true;
  }
  bool end_array() override {
    stack_.pop_back();
    return true;
  }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception&) override {
    // The failing value is the next one in the innermost container.
    if (!stack_.empty() && !stack_.back().object) ++stack_.back().index;
    path_.clear();
    for (const auto& level : stack_) {
      if (level.object) {
        if (!path_.empty()) path_.push_back('.');
        path_.append(level.key);
      } else {
        path_.push_back('[');
        path_.append(std::to_string(level.index));
        path_.push_back(']');
      }
    }
    return false;
  }

 private:
  struct Level {
    bool object;
    int index;
    std::string key;
  };
  bool value() {
    if (!stack_.empty() && !stack_.back().object) ++stack_.back().index;
    return true;
  }
  std::vector<Level> stack_;
  std::string path_;
};

const char* type_name(const Json& v) {
  if (v.is_null()) return "null";
  if (v.is_boolean()) return "a boolean";
  if (v.is_number()) return "a number";
  if (v.is_string()) return "a string";
  if (v.is_array()) return "an array";
  return "an object";
}

}  // namespace

Expected<Json> parse_json_body(std::string_view text) {
  if (too_deep(text)) {
    return api_error(400, "malformed_json",
                     "JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels");
  }
  // nlohmann throws out_of_range for numbers that overflow a double even when asked not to
  // throw, so both kinds of failure are caught here.
  Json doc;
  try {
    doc = Json::parse(text.begin(), text.end());
  } catch (const Json::out_of_range& e) {
    OverflowPath finder;
    (void)Json::sax_parse(text.begin(), text.end(), &finder);
    return api_error(400, "not_finite",
                     std::string("a number is too large for a double: ") + e.what(), finder.path());
  } catch (const Json::exception& e) {
    return api_error(400, "malformed_json", std::string("the body is not valid JSON: ") + e.what());
  }
  if (auto p = non_finite_path(doc, "")) {
    return api_error(400, "not_finite", "a number is not finite (or too large for a double)", *p);
  }
  return doc;
}

ObjectReader::ObjectReader(const Json& object, std::string path)
    : object_(object), path_(std::move(path)) {
  if (!object_.is_object()) {
    fail(api_error(400, "invalid_type",
                   std::string("expected an object, got ") + type_name(object_), path_));
  }
}

void ObjectReader::fail(ApiError error) {
  if (!error_) error_ = std::move(error);
}

std::string ObjectReader::field(std::string_view key) const {
  return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
}

const Json* ObjectReader::get(std::string_view key, bool required) {
  if (error_) return nullptr;
  known_.emplace_back(key);
  const auto it = object_.find(key);
  if (it == object_.end() || it->is_null()) {
    if (required) fail(api_error(400, "missing_field", "required field missing", field(key)));
    return nullptr;
  }
  return &*it;
}

bool ObjectReader::has(std::string_view key) {
  return get(key, false) != nullptr;
}

std::optional<double> ObjectReader::number(std::string_view key, bool required) {
  const Json* v = get(key, required);
  if (!v) return std::nullopt;
  if (!v->is_number()) {
    fail(api_error(400, "invalid_type", std::string("expected a number, got ") + type_name(*v),
                   field(key)));
    return std::nullopt;
  }
  const double x = v->get<double>();
  if (!std::isfinite(x)) {
    fail(api_error(400, "not_finite", "not a finite number", field(key)));
    return std::nullopt;
  }
  return x;
}

std::optional<int> ObjectReader::integer(std::string_view key, bool required) {
  const Json* v = get(key, required);
  if (!v) return std::nullopt;
  double x = 0;
  if (v->is_number_integer()) {
    if (v->is_number_unsigned()
            ? v->get<std::uint64_t>() > 2147483647ULL
            : (v->get<std::int64_t>() > 2147483647LL || v->get<std::int64_t>() < -2147483648LL)) {
      fail(api_error(422, "out_of_range", "integer out of range", field(key)));
      return std::nullopt;
    }
    return static_cast<int>(v->get<std::int64_t>());
  }
  if (v->is_number_float()) x = v->get<double>();
  if (!v->is_number() || x != std::floor(x)) {
    fail(api_error(400, "invalid_type", std::string("expected an integer, got ") + type_name(*v),
                   field(key)));
    return std::nullopt;
  }
  if (std::abs(x) > 2147483647.0) {
    fail(api_error(422, "out_of_range", "integer out of range", field(key)));
    return std::nullopt;
  }
  return static_cast<int>(x);
}

std::optional<bool> ObjectReader::boolean(std::string_view key, bool required) {
  const Json* v = get(key, required);
  if (!v) return std::nullopt;
  if (!v->is_boolean()) {
    fail(api_error(400, "invalid_type", std::string("expected a boolean, got ") + type_name(*v),
                   field(key)));
    return std::nullopt;
  }
  return v->get<bool>();
}

std::optional<std::string> ObjectReader::string(std::string_view key, bool required) {
  const Json* v = get(key, required);
  if (!v) return std::nullopt;
  if (!v->is_string()) {
    fail(api_error(400, "invalid_type", std::string("expected a string, got ") + type_name(*v),
                   field(key)));
    return std::nullopt;
  }
  return v->get<std::string>();
}

const Json* ObjectReader::object(std::string_view key, bool required) {
  const Json* v = get(key, required);
  if (!v) return nullptr;
  if (!v->is_object()) {
    fail(api_error(400, "invalid_type", std::string("expected an object, got ") + type_name(*v),
                   field(key)));
    return nullptr;
  }
  return v;
}

const Json* ObjectReader::array(std::string_view key, bool required) {
  const Json* v = get(key, required);
  if (!v) return nullptr;
  if (!v->is_array()) {
    fail(api_error(400, "invalid_type", std::string("expected an array, got ") + type_name(*v),
                   field(key)));
    return nullptr;
  }
  return v;
}

std::optional<Eigen::VectorXd> ObjectReader::vector(std::string_view key, bool required) {
  const Json* v = get(key, required);
  if (!v) return std::nullopt;
  auto out = read_vector(*v, field(key));
  if (!out) {
    fail(out.error());
    return std::nullopt;
  }
  return *out;
}

void ObjectReader::finish() {
  if (error_) return;
  for (auto it = object_.begin(); it != object_.end(); ++it) {
    if (std::find(known_.begin(), known_.end(), it.key()) == known_.end()) {
      fail(api_error(400, "unknown_field", "unknown field", field(it.key())));
      return;
    }
  }
}

Expected<Eigen::VectorXd> read_vector(const Json& value, const std::string& path) {
  if (!value.is_array()) {
    return api_error(400, "invalid_type",
                     std::string("expected an array of numbers, got ") + type_name(value), path);
  }
  Eigen::VectorXd out(static_cast<Eigen::Index>(value.size()));
  for (std::size_t k = 0; k < value.size(); ++k) {
    const std::string p = path + "[" + std::to_string(k) + "]";
    if (!value[k].is_number()) {
      return api_error(400, "invalid_type",
                       std::string("expected a number, got ") + type_name(value[k]), p);
    }
    const double x = value[k].get<double>();
    if (!std::isfinite(x)) return api_error(400, "not_finite", "not a finite number", p);
    out(static_cast<Eigen::Index>(k)) = x;
  }
  return out;
}

bool is_plain_identifier(std::string_view text) {
  if (text.empty() || text.size() > 64) return false;
  return std::all_of(text.begin(), text.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-';
  });
}

Json vector_json(const Eigen::VectorXd& v) {
  Json out = Json::array();
  for (Eigen::Index k = 0; k < v.size(); ++k) out.push_back(number_or_null(v(k)));
  return out;
}

ApiError from_solver(const solver::Error& error) {
  switch (error.code) {
    case solver::ErrorCode::invalid_argument:
      return api_error(400, "invalid_argument", error.message, error.field);
    case solver::ErrorCode::out_of_range:
      return api_error(422, "out_of_range", error.message, error.field);
    case solver::ErrorCode::invalid_track:
    case solver::ErrorCode::parse_error:
      return api_error(400, "invalid_track", error.message, error.field);
    case solver::ErrorCode::io_error:
      break;
  }
  return api_error(500, "internal", error.message, error.field);
}

Json error_object(const ApiError& error) {
  Json e = {{"code", error.code}, {"message", error.message}, {"field", error.field}};
  if (error.retry_after_ms > 0) e["retry_after_ms"] = std::ceil(error.retry_after_ms);
  return e;
}

std::string error_body(const ApiError& error) {
  const Json body = {{"error", error_object(error)}};
  return body.dump(-1, ' ', false, Json::error_handler_t::replace);
}

}  // namespace rapid::server
