#pragma once
// INTERIM (replaced by the method registry of the API server): the shape the back-ends
// register their methods through.
#include <boost/json/object.hpp>
#include <cstdint>
#include <functional>
#include <lidar/proto/result.hpp>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::proto {

struct CallContext {
    std::uint64_t session = 0;
    bool is_operator = false;
};
using Reply = std::function<void(Result<boost::json::object>)>;
using Handler = std::function<void(const boost::json::object&, const CallContext&, Reply)>;

struct MethodSpec {
    std::string name;
    bool read_only = false;
    std::string summary;
    Handler handler;
};

class MethodRegistry {
  public:
    void add(MethodSpec spec) {
        if (find(spec.name) != nullptr) throw std::logic_error("duplicate method " + spec.name);
        methods_.push_back(std::move(spec));
    }
    [[nodiscard]] const MethodSpec* find(std::string_view name) const {
        for (const auto& m : methods_)
            if (m.name == name) return &m;
        return nullptr;
    }

  private:
    std::vector<MethodSpec> methods_;
};

}  // namespace lidar::proto
