// Shared helpers for the model tests: reference comparisons with stated tolerances.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>

#include "lidar/model/efficiency.hpp"
#include "lidar/model/parameters.hpp"

namespace lidar::model::test {

// Expects `build` to throw ParameterError naming `name` in both the accessor and the
// message ("<name> = <value> ... <allowed>", `allowed` its expected start).
inline void expect_rejects(const std::string& name, const std::function<void()>& build,
                           const std::string& allowed = "must be") {
    try {
        build();
        ADD_FAILURE() << name << ": accepted";
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), name);
        const std::string what = e.what();
        EXPECT_NE(what.find(name + " = "), std::string::npos) << what;
        EXPECT_NE(what.find(allowed), std::string::npos) << what;
    }
}

// A scene and the name the test messages give it.
struct NamedScene {
    const char* name;
    Scene scene;
};

// Fig. 6 scene with a modified alignment (SI units).
inline Scene fig6_with(const AlignmentValues& a, BeamProfile profile = BeamProfile::gaussian,
                       double truncation = 1.0) {
    return Scene(Receiver(0.40, 1.00, 0.05), Fiber(1e-3, 0.2),
                 Beam(0.05, 0.09e-3, profile, truncation), Alignment(a));
}

// The reference is the same reduction run in long double at a tolerance of 1e-16: its
// quadrature and rounding errors are at least three orders of magnitude below any
// tolerance asserted in double (1e-12 and looser), so a disagreement larger than the
// requested tolerance is an error of the double-precision result.
inline ::testing::AssertionResult within_requested_tolerance(const Scene& scene, double z,
                                                             double tol, bool cone = true) {
    const ExactModel model(scene, ExactOptions{tol, cone});
    const EfficiencyResult r = model.at(z);
    const ExtendedResult ref = exact_efficiency_extended(scene, z, 1e-16L, cone);
    const double truth = static_cast<double>(ref.eta);
    const double err = std::abs(r.eta - truth);
    if (!std::isfinite(r.eta) || r.eta < 0.0 || r.eta > 1.0) {
        return ::testing::AssertionFailure() << "eta = " << r.eta << " at z = " << z;
    }
    if (!r.converged) {
        return ::testing::AssertionFailure()
               << "not converged at z = " << z << ", estimate " << r.error_estimate;
    }
    if (err > tol) {
        return ::testing::AssertionFailure()
               << "z = " << z << ": |eta - ref| = " << err << " exceeds tol " << tol << " (eta "
               << r.eta << ", ref " << truth << ")";
    }
    // Honest estimate: never below the true error (allow 4 ulp of eta for the reference's
    // own conversion to double).
    if (err > r.error_estimate + 4.0 * 2.2e-16) {
        return ::testing::AssertionFailure() << "z = " << z << ": true error " << err
                                             << " above the estimate " << r.error_estimate;
    }
    if (r.error_estimate > tol) {
        return ::testing::AssertionFailure()
               << "estimate " << r.error_estimate << " above tol " << tol << " though converged";
    }
    return ::testing::AssertionSuccess();
}

}  // namespace lidar::model::test
