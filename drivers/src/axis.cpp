#include <lidar/drivers/axis.hpp>

namespace lidar::drivers {

std::string_view to_string(Axis a) noexcept {
    switch (a) {
        case Axis::z:
            return "z";
        case Axis::x:
            return "x";
        case Axis::y:
            return "y";
        case Axis::tip:
            return "tip";
        case Axis::tilt:
            return "tilt";
    }
    return "?";
}

}  // namespace lidar::drivers
