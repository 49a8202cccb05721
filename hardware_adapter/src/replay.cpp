#include <fstream>
#include <sstream>

#include "rapid/adapter/mocap.hpp"

namespace rapid::adapter {

std::unique_ptr<ReplaySource> ReplaySource::open(const std::string& path, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = "cannot read " + path;
    return nullptr;
  }
  auto src = std::unique_ptr<ReplaySource>(new ReplaySource());
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#' || line[0] == 't') continue;
    std::stringstream ss(line);
    std::string cell;
    std::vector<std::string> cells;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (cells.size() != 6) {
      *error = path + ":" + std::to_string(n) + ": expected t,frame,x,y,z,yaw";
      return nullptr;
    }
    Pose p;
    try {
      p.stamp = std::stod(cells[0]);
      p.frame = cells[1];
      p.x = std::stod(cells[2]);
      p.y = std::stod(cells[3]);
      p.z = std::stod(cells[4]);
      p.yaw = std::stod(cells[5]);
    } catch (const std::exception&) {
      *error = path + ":" + std::to_string(n) + ": not a number";
      return nullptr;
    }
    if (!src->rows_.empty() && p.stamp < src->rows_.back().stamp) {
      *error = path + ":" + std::to_string(n) + ": time stamps go backwards";
      return nullptr;
    }
    src->rows_.push_back(p);
  }
  if (src->rows_.empty()) {
    *error = path + ": no poses";
    return nullptr;
  }
  return src;
}

void ReplaySource::poll(double now, std::vector<Pose>* out) {
  if (start_ < 0) start_ = now;
  const double t0 = rows_.front().stamp;
  while (next_ < rows_.size() && rows_[next_].stamp - t0 <= now - start_ + 1e-9)
    out->push_back(rows_[next_++]);
}

}  // namespace rapid::adapter
