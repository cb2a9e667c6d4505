// The profiles document (profiles_file.hpp). This is the one translation unit of the tool
// that compiles Boost.JSON's implementation (header-only use).
#include "profiles_file.hpp"

#include <array>
#include <boost/json/src.hpp>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <variant>

#include "records.hpp"
#include "scene_options.hpp"

namespace lidar::cli {
namespace {

namespace json = boost::json;

// --------------------------------------------------------------------------------------
// Parsing: Boost.JSON's parser with a handler that builds the same DOM as json::parser,
// except that numbers with a fraction or exponent are converted by std::from_chars. Boost
// 1.81's own conversion is not always correctly rounded (it can be an ulp or two off), and
// the file must give back exactly the doubles that were written.

class ExactNumbersHandler {
  public:
    static constexpr std::size_t max_object_size = json::object::max_size();
    static constexpr std::size_t max_array_size = json::array::max_size();
    static constexpr std::size_t max_key_size = json::string::max_size();
    static constexpr std::size_t max_string_size = json::string::max_size();

    json::value_stack st;

    bool on_document_begin(json::error_code& /*ec*/) { return true; }
    bool on_document_end(json::error_code& /*ec*/) { return true; }
    bool on_object_begin(json::error_code& /*ec*/) { return true; }
    bool on_object_end(std::size_t n, json::error_code& /*ec*/) {
        st.push_object(n);
        return true;
    }
    bool on_array_begin(json::error_code& /*ec*/) { return true; }
    bool on_array_end(std::size_t n, json::error_code& /*ec*/) {
        st.push_array(n);
        return true;
    }
    bool on_key_part(json::string_view s, std::size_t /*n*/, json::error_code& /*ec*/) {
        st.push_chars(s);
        return true;
    }
    bool on_key(json::string_view s, std::size_t /*n*/, json::error_code& /*ec*/) {
        st.push_key(s);
        return true;
    }
    bool on_string_part(json::string_view s, std::size_t /*n*/, json::error_code& /*ec*/) {
        st.push_chars(s);
        return true;
    }
    bool on_string(json::string_view s, std::size_t /*n*/, json::error_code& /*ec*/) {
        st.push_string(s);
        return true;
    }
    // A number split over several input buffers arrives in parts; the last part comes with
    // the value.
    bool on_number_part(json::string_view s, json::error_code& /*ec*/) {
        number_.append(s.data(), s.size());
        return true;
    }
    bool on_int64(std::int64_t i, json::string_view /*s*/, json::error_code& /*ec*/) {
        number_.clear();
        st.push_int64(i);
        return true;
    }
    bool on_uint64(std::uint64_t u, json::string_view /*s*/, json::error_code& /*ec*/) {
        number_.clear();
        st.push_uint64(u);
        return true;
    }
    bool on_double(double d, json::string_view s, json::error_code& /*ec*/) {
        number_.append(s.data(), s.size());
        double exact = 0.0;
        const char* const end = number_.data() + number_.size();
        const auto [ptr, ec] = std::from_chars(number_.data(), end, exact);
        // Out of the double range, Boost's value (infinity or 0) stands; the checks below
        // reject infinities.
        st.push_double(ec == std::errc{} && ptr == end ? exact : d);
        number_.clear();
        return true;
    }
    bool on_bool(bool b, json::error_code& /*ec*/) {
        st.push_bool(b);
        return true;
    }
    bool on_null(json::error_code& /*ec*/) {
        st.push_null();
        return true;
    }
    bool on_comment_part(json::string_view /*s*/, json::error_code& /*ec*/) { return true; }
    bool on_comment(json::string_view /*s*/, json::error_code& /*ec*/) { return true; }

  private:
    std::string number_;
};

// "line L, column C (byte B)" of a byte offset, 1-based, columns counted in bytes.
std::string position_of(std::string_view text, std::size_t offset) {
    std::size_t line = 1;
    std::size_t line_start = 0;
    for (std::size_t i = 0; i < offset && i < text.size(); ++i) {
        if (text[i] == '\n') {
            ++line;
            line_start = i + 1;
        }
    }
    return "line " + std::to_string(line) + ", column " + std::to_string(offset - line_start + 1) +
           " (byte " + std::to_string(offset) + ")";
}

json::value parse_exact(std::string_view text) {
    json::basic_parser<ExactNumbersHandler> parser{json::parse_options{}};
    parser.handler().st.reset();
    json::error_code ec;
    const std::size_t used = parser.write_some(false, text.data(), text.size(), ec);
    if (ec) {
        throw ProfilesFileError(position_of(text, used) + ": not valid JSON: " + ec.message());
    }
    if (used < text.size()) {
        throw ProfilesFileError(position_of(text, used) +
                                ": not valid JSON: more text after the document");
    }
    return parser.handler().st.release();
}

// --------------------------------------------------------------------------------------
// Navigation with JSON paths for the messages.

std::string kind_of(const json::value& v) {
    switch (v.kind()) {
        case json::kind::null:
            return "null";
        case json::kind::bool_:
            return "a boolean";
        case json::kind::int64:
        case json::kind::uint64:
        case json::kind::double_:
            return "a number";
        case json::kind::string:
            return "a string";
        case json::kind::array:
            return "an array";
        case json::kind::object:
            return "an object";
    }
    return "something else";
}

[[noreturn]] void fail(const std::string& path, const std::string& message) {
    throw ProfilesFileError(path + ": " + message);
}

[[noreturn]] void wrong_type(const std::string& path, const json::value& v,
                             std::string_view expected) {
    fail(path, "expected " + std::string(expected) + ", got " + kind_of(v));
}

// Any JSON number as a double: integers as written, fractions and exponents exactly.
std::optional<double> number_of(const json::value& v) {
    if (v.is_double()) return v.get_double();
    if (v.is_int64()) return static_cast<double>(v.get_int64());
    if (v.is_uint64()) return static_cast<double>(v.get_uint64());
    return std::nullopt;
}

// A value in the document and its JSON path.
class Node {
  public:
    Node(const json::value& value, std::string path) : value_(value), path_(std::move(path)) {}

    [[nodiscard]] const std::string& path() const noexcept { return path_; }
    [[nodiscard]] const json::value& value() const noexcept { return value_; }

    /// The member `key` of this object.
    [[nodiscard]] Node operator[](std::string_view key) const {
        const std::string child = path_.empty() ? std::string(key) : path_ + "." + std::string(key);
        const json::object& o = object();
        const auto it = o.find(json::string_view(key.data(), key.size()));
        if (it == o.end()) fail(child, "missing");
        return Node(it->value(), child);
    }

    [[nodiscard]] const json::object& object() const {
        if (!value_.is_object()) wrong_type(path_or_document(), value_, "an object");
        return value_.get_object();
    }
    [[nodiscard]] const json::array& array() const {
        if (!value_.is_array()) wrong_type(path_, value_, "an array");
        return value_.get_array();
    }
    [[nodiscard]] Node element(std::size_t i) const { return Node(array().at(i), element_path(i)); }
    [[nodiscard]] std::string element_path(std::size_t i) const {
        return path_ + "[" + std::to_string(i) + "]";
    }

    [[nodiscard]] double number() const {
        const auto d = number_of(value_);
        if (!d) wrong_type(path_, value_, "a number");
        if (!std::isfinite(*d))
            fail(path_, "expected a finite number (outside the range of a double)");
        return *d;
    }
    /// A whole number >= 0 (an integer, or a double with no fraction up to 2^53).
    [[nodiscard]] std::uint64_t whole() const {
        if (value_.is_uint64()) return value_.get_uint64();
        if (value_.is_int64() && value_.get_int64() >= 0) {
            return static_cast<std::uint64_t>(value_.get_int64());
        }
        constexpr double kLargestExact = 9007199254740992.0;  // 2^53
        if (value_.is_double()) {
            const double d = value_.get_double();
            if (d >= 0.0 && d <= kLargestExact && std::floor(d) == d) {
                return static_cast<std::uint64_t>(d);
            }
        }
        if (!number_of(value_)) wrong_type(path_, value_, "a whole number");
        fail(path_, "expected a whole number >= 0");
    }
    [[nodiscard]] std::string_view string() const {
        if (!value_.is_string()) wrong_type(path_, value_, "a string");
        const json::string& s = value_.get_string();
        return {s.data(), s.size()};
    }

  private:
    [[nodiscard]] std::string path_or_document() const {
        return path_.empty() ? "document" : path_;
    }

    const json::value& value_;
    std::string path_;
};

std::string quoted(std::string_view text) {
    return "\"" + std::string(text) + "\"";
}

// --------------------------------------------------------------------------------------
// The names that differ between the versions: version 1 named the optics by the paper's
// symbols and spelt values its own way; version 2 uses the names of the configuration and
// the other tools (docs/GLOSSARY.md). Everything else is the same in both.

struct Names {
    std::string_view mirror_diameter, focal_length, obstruction_diameter, core_diameter,
        numerical_aperture, beam_diameter, beam_divergence;
    std::string_view top_hat, photon_counting;
    std::string_view mv_per_photoelectron, noise_rms, offset, input_range;
    std::string_view position;
};

constexpr Names kVersion1{"D_m",
                          "f_m",
                          "Do_m",
                          "df_m",
                          "na",
                          "Dt_m",
                          "theta_rad",
                          "tophat",
                          "photon_counting",
                          "mV_per_photoelectron",
                          "noise_rms_mV",
                          "offset_mV",
                          "input_range_mV",
                          "stage_position_um"};
constexpr Names kVersion2{
    "mirror_diameter_m",  "focal_length_m",       "obstruction_diameter_m", "core_diameter_m",
    "numerical_aperture", "beam_diameter_m",      "beam_divergence_rad",    "top-hat",
    "photon-counting",    "mv_per_photoelectron", "noise_rms_mv",           "offset_mv",
    "input_range_mv",     "position_um"};

// --------------------------------------------------------------------------------------
// The instrument.

// The JSON key of each optics parameter, by the model's name for it (ParameterError).
std::string optics_key(const std::string& parameter, const Names& n) {
    const std::array<std::pair<std::string_view, std::string_view>, 8> keys{{
        {"D", n.mirror_diameter},
        {"f", n.focal_length},
        {"D_o", n.obstruction_diameter},
        {"d_f", n.core_diameter},
        {"A_n", n.numerical_aperture},
        {"D_t", n.beam_diameter},
        {"theta", n.beam_divergence},
        {"truncation", "truncation"},
    }};
    for (const auto& [p, key] : keys) {
        if (p == parameter) return "instrument." + std::string(key);
    }
    return "instrument";
}

model::Scene read_optics(const Node& in, const Names& n) {
    const double D = in[n.mirror_diameter].number();
    const double f = in[n.focal_length].number();
    const double D_o = in[n.obstruction_diameter].number();
    const double d_f = in[n.core_diameter].number();
    const double A_n = in[n.numerical_aperture].number();
    const double D_t = in[n.beam_diameter].number();
    const double theta = in[n.beam_divergence].number();
    const Node profile = in["profile"];
    const std::string_view name = profile.string();
    if (name != "gaussian" && name != n.top_hat) {
        fail(profile.path(),
             "expected \"gaussian\" or " + quoted(n.top_hat) + ", got " + quoted(name));
    }
    const double truncation = in["truncation"].number();
    try {
        // The alignment is what the estimator assumes: coaxial, q set per profile.
        return model::Scene(model::Receiver(D, f, D_o), model::Fiber(d_f, A_n),
                            model::Beam(D_t, theta,
                                        name == "gaussian" ? model::BeamProfile::gaussian
                                                           : model::BeamProfile::top_hat,
                                        truncation),
                            model::Alignment());
    } catch (const model::ParameterError& e) {
        fail(optics_key(e.parameter(), n), e.what());
    }
}

model::Detector read_detector(const Node& d, const Names& n) {
    const Node kind = d["kind"];
    const std::string_view name = kind.string();
    model::Detector detector;
    if (name == n.photon_counting) {
        detector = model::PhotonCountingDetector{.efficiency = d["efficiency"].number(),
                                                 .dead_time_s = d["dead_time_s"].number(),
                                                 .dark_rate_hz = d["dark_rate_hz"].number()};
    } else if (name == "analog") {
        model::AnalogDetector a;
        a.efficiency = d["efficiency"].number();
        a.mV_per_photoelectron = d[n.mv_per_photoelectron].number();
        a.excess_noise_factor = d["excess_noise_factor"].number();
        a.noise_rms_mV = d[n.noise_rms].number();
        a.offset_mV = d[n.offset].number();
        const Node bits = d["adc_bits"];
        const std::uint64_t b = bits.whole();
        if (b > std::numeric_limits<unsigned>::max()) fail(bits.path(), "too large");
        a.adc_bits = static_cast<unsigned>(b);
        a.input_range_mV = d[n.input_range].number();
        detector = a;
    } else {
        fail(kind.path(),
             "expected " + quoted(n.photon_counting) + " or \"analog\", got " + quoted(name));
    }
    // The model checks detector fields where a signal scene is built; a scene with this
    // detector applies the same checks to a file's values.
    try {
        (void)model::SignalScene::reference().with_detector(detector);
    } catch (const model::ParameterError& e) {
        fail(d.path(), e.what());
    }
    return detector;
}

model::FocusInstrument read_instrument(const Node& in, const Names& n) {
    (void)in.object();
    model::Scene optics = read_optics(in, n);
    model::Detector detector = read_detector(in["detector"], n);

    const Node pulse = in["pulse_length_m"];
    const double pulse_length_m = pulse.number();
    // The laser's limit: a pulse of at most 1 us, L = c tau/2.
    constexpr double kMaxPulseLength_m = 0.5 * model::kSpeedOfLight_m_per_s * 1e-6;
    if (!(pulse_length_m >= 0.0 && pulse_length_m <= kMaxPulseLength_m)) {
        fail(pulse.path(), round_trip(pulse_length_m) + " is out of range: must be in [0, " +
                               round_trip(kMaxPulseLength_m) + "] m (a pulse of at most 1 us)");
    }
    const Node interval = in["sample_interval_s"];
    const double sample_interval_s = interval.number();
    try {
        (void)model::Sampling(sample_interval_s, 16);  // the digitizer's range of intervals
    } catch (const model::ParameterError& e) {
        fail(interval.path(), e.what());
    }
    const Node sign = in["sign"];
    const auto s = number_of(sign.value());
    if (!s || (*s != 1.0 && *s != -1.0)) fail(sign.path(), "expected +1 or -1");

    return model::FocusInstrument{.optics = std::move(optics),
                                  .detector = std::move(detector),
                                  .pulse_length_m = pulse_length_m,
                                  .sample_interval_s = sample_interval_s,
                                  .sign = *s > 0.0 ? +1 : -1};
}

// --------------------------------------------------------------------------------------
// The profiles.

model::Profile read_profile(const Node& p, model::DetectorKind kind, const model::Profile* first,
                            const Names& n) {
    (void)p.object();
    model::Profile profile;
    profile.stage_position_um = p[n.position].number();
    const Node shots = p["shots"];
    profile.shots = shots.whole();
    if (profile.shots < 1) fail(shots.path(), "0 is out of range: must be >= 1");
    profile.bin_width_m = p["bin_width_m"].number();
    profile.first_bin_range_m = p["first_bin_range_m"].number();
    const Node k = p["kind"];
    const std::string_view name = k.string();
    if (name != n.photon_counting && name != "analog") {
        fail(k.path(),
             "expected " + quoted(n.photon_counting) + " or \"analog\", got " + quoted(name));
    }
    const std::string_view expected =
        kind == model::DetectorKind::analog ? "analog" : n.photon_counting;
    if (name != expected) {
        fail(k.path(), quoted(name) + " differs from the instrument's detector (" +
                           std::string(expected) + ")");
    }
    profile.kind = kind;

    const Node values = p["values"];
    const json::array& a = values.array();
    if (first != nullptr && a.size() != first->values.size()) {
        fail(values.path(), std::to_string(a.size()) + " bins, but profiles[0] has " +
                                std::to_string(first->values.size()));
    }
    profile.values.reserve(a.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
        const auto v = number_of(a[i]);
        if (!v) wrong_type(values.element_path(i), a[i], "a number");
        if (!std::isfinite(*v)) {
            fail(values.element_path(i),
                 "expected a finite number (outside the range of a double)");
        }
        if (kind == model::DetectorKind::photon_counting && *v < 0.0) {
            fail(values.element_path(i), round_trip(*v) + " is negative: photon counts are >= 0");
        }
        profile.values.push_back(*v);
    }
    return profile;
}

}  // namespace

void write_instrument(JsonWriter& json, const model::FocusInstrument& instrument,
                      double wavelength_m, double repetition_rate_hz) {
    const model::Scene& o = instrument.optics;
    const Names& n = kVersion2;
    json.begin_object();
    json.field(n.mirror_diameter, o.receiver().mirror_diameter_m())
        .field(n.focal_length, o.receiver().focal_length_m())
        .field(n.obstruction_diameter, o.receiver().obstruction_diameter_m())
        .field(n.core_diameter, o.fiber().core_diameter_m())
        .field(n.numerical_aperture, o.fiber().numerical_aperture())
        .field(n.beam_diameter, o.beam().initial_diameter_m())
        .field(n.beam_divergence, o.beam().divergence_rad())
        .field("profile",
               o.beam().profile() == model::BeamProfile::gaussian ? "gaussian" : n.top_hat)
        .field("truncation", o.beam().truncation());
    json.key("detector").begin_object();
    if (const auto* pc = std::get_if<model::PhotonCountingDetector>(&instrument.detector)) {
        json.field("kind", n.photon_counting)
            .field("efficiency", pc->efficiency)
            .field("dead_time_s", pc->dead_time_s)
            .field("dark_rate_hz", pc->dark_rate_hz);
    } else {
        const auto& a = std::get<model::AnalogDetector>(instrument.detector);
        json.field("kind", "analog")
            .field("efficiency", a.efficiency)
            .field(n.mv_per_photoelectron, a.mV_per_photoelectron)
            .field("excess_noise_factor", a.excess_noise_factor)
            .field(n.noise_rms, a.noise_rms_mV)
            .field(n.offset, a.offset_mV)
            .field("adc_bits", std::uint64_t{a.adc_bits})
            .field(n.input_range, a.input_range_mV);
    }
    json.end_object();
    json.field("pulse_length_m", instrument.pulse_length_m)
        .field("sample_interval_s", instrument.sample_interval_s)
        .field("wavelength_nm", wavelength_m * 1e9)
        .field("repetition_rate_hz", repetition_rate_hz)
        .key("sign")
        .integer(instrument.sign);
    json.end_object();
}

void write_profile(JsonWriter& json, const model::Profile& profile) {
    json.begin_object()
        .field(kVersion2.position, profile.stage_position_um)
        .field("shots", profile.shots)
        .field("bin_width_m", profile.bin_width_m)
        .field("first_bin_range_m", profile.first_bin_range_m)
        .field("kind", detector_kind_name(profile.kind));
    json.key("values").begin_array();
    for (const double v : profile.values) json.value(v);
    json.end_array().end_object();
}

ProfileSet read_profile_set(std::string_view text) {
    const json::value document = parse_exact(text);
    const Node root(document, "");
    (void)root.object();

    const Node format = root["format"];
    if (format.string() != kProfilesFormat) {
        fail(format.path(),
             "expected " + quoted(kProfilesFormat) + ", got " + quoted(format.string()));
    }
    const Node version = root["version"];
    const auto v = number_of(version.value());
    if (!v) wrong_type(version.path(), version.value(), "a number");
    if (*v != 1.0 && *v != static_cast<double>(kProfilesVersion)) {
        fail(version.path(), round_trip(*v) + " is not supported (this tool reads versions 1 to " +
                                 std::to_string(kProfilesVersion) + ")");
    }
    const Names& names = *v == 1.0 ? kVersion1 : kVersion2;

    model::FocusInstrument instrument = read_instrument(root["instrument"], names);
    const model::DetectorKind kind =
        std::holds_alternative<model::AnalogDetector>(instrument.detector)
            ? model::DetectorKind::analog
            : model::DetectorKind::photon_counting;
    const Node profiles = root["profiles"];
    const std::size_t n = profiles.array().size();
    std::vector<model::Profile> read;
    read.reserve(n);
    for (std::size_t k = 0; k < n; ++k) {
        read.push_back(
            read_profile(profiles.element(k), kind, k == 0 ? nullptr : &read.front(), names));
    }
    return ProfileSet{std::move(instrument), std::move(read)};
}

}  // namespace lidar::cli
