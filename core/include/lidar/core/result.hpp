#pragma once
// core::Result<T, E>: a value of type T, or an error of type E that says why there is none.
// Every library of the tree returns it on paths that can fail without that being a bug
// (hardware, requests from outside), and names its own error type once:
//
//   lidar::drivers: template <class T> using Result = core::Result<T, drivers::Error>;
//   lidar::proto:   template <class T> using Result = core::Result<T, proto::RpcError>;
//
// Construction is implicit from either a T or an E, so `return value;` and
// `return error;` both work in a function returning Result<T, E>. Result<void, E> (a
// Status) holds only the error, or nothing. Cheap to move; no exceptions on the failure
// path: value() on an error and error() on a value are bugs, caught by assert().
#include <cassert>
#include <optional>
#include <type_traits>
#include <utility>
#include <variant>

namespace lidar::core {

template <class T, class E>
class [[nodiscard]] Result {
    static_assert(!std::is_same_v<std::remove_cv_t<T>, std::remove_cv_t<E>>,
                  "a Result whose value and error types are the same cannot tell them apart");
    static_assert(!std::is_reference_v<T> && !std::is_reference_v<E>,
                  "a Result holds values, not references");

  public:
    using value_type = T;
    using error_type = E;

    Result(T value)
        : v_(std::in_place_index<0>, std::move(value)) {}  // NOLINT(google-explicit-constructor)
    Result(E error)
        : v_(std::in_place_index<1>, std::move(error)) {}  // NOLINT(google-explicit-constructor)

    [[nodiscard]] bool ok() const noexcept { return v_.index() == 0; }
    explicit operator bool() const noexcept { return ok(); }

    T& value() & {
        assert(ok());
        return std::get<0>(v_);
    }
    const T& value() const& {
        assert(ok());
        return std::get<0>(v_);
    }
    T&& value() && {
        assert(ok());
        return std::get<0>(std::move(v_));
    }
    const E& error() const {
        assert(!ok());
        return std::get<1>(v_);
    }
    T* operator->() { return &value(); }
    const T* operator->() const { return &value(); }

  private:
    std::variant<T, E> v_;
};

template <class E>
class [[nodiscard]] Result<void, E> {
  public:
    using value_type = void;
    using error_type = E;

    Result() = default;
    Result(E error) : error_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

    [[nodiscard]] bool ok() const noexcept { return !error_.has_value(); }
    explicit operator bool() const noexcept { return ok(); }
    const E& error() const {
        assert(!ok());
        return *error_;
    }

  private:
    std::optional<E> error_;
};

}  // namespace lidar::core
