// Learning curves drawn with OpenCV's primitives (curves_png.hpp).
#include "train/curves_png.hpp"

#include "io/image_io.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>

namespace gcray::train {

namespace {

struct Series {
    std::string label;
    cv::Scalar colour; // BGR
    std::vector<double> x, y;
};

const cv::Scalar kColours[] = {{200, 60, 30}, {40, 140, 40}, {30, 30, 200}, {160, 40, 160},
                               {20, 20, 20},  {0, 140, 220}, {140, 140, 0}, {90, 90, 90}};

std::string tick_label(double v, bool log_scale) {
    char buf[32];
    if (log_scale)
        std::snprintf(buf, sizeof buf, "1e%d", static_cast<int>(std::lround(v)));
    else if (std::fabs(v) >= 1000)
        std::snprintf(buf, sizeof buf, "%.0fk", v / 1000);
    else
        std::snprintf(buf, sizeof buf, "%.2g", v);
    return buf;
}

// One panel in `area` of `img`: axes, ticks, the series and a legend. log_scale plots log10(y)
// (non-positive values are skipped).
void draw_panel(cv::Mat& img, const cv::Rect& area, const std::string& title,
                std::vector<Series> series, bool log_scale, double y_lo_fixed, double y_hi_fixed) {
    const cv::Rect plot(area.x + 60, area.y + 30, area.width - 80, area.height - 70);
    cv::rectangle(img, plot, cv::Scalar(0, 0, 0), 1);
    cv::putText(img, title, {area.x + 60, area.y + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo;
    double y_lo = x_lo, y_hi = -x_lo;
    for (Series& s : series) {
        for (std::size_t i = 0; i < s.y.size(); ++i) {
            if (log_scale)
                s.y[i] = s.y[i] > 0 ? std::log10(s.y[i]) : std::numeric_limits<double>::quiet_NaN();
            if (!std::isfinite(s.y[i]))
                continue;
            x_lo = std::min(x_lo, s.x[i]);
            x_hi = std::max(x_hi, s.x[i]);
            y_lo = std::min(y_lo, s.y[i]);
            y_hi = std::max(y_hi, s.y[i]);
        }
    }
    if (!std::isfinite(x_lo))
        return; // nothing yet
    if (std::isfinite(y_lo_fixed))
        y_lo = y_lo_fixed;
    if (std::isfinite(y_hi_fixed))
        y_hi = y_hi_fixed;
    if (log_scale) {
        y_lo = std::floor(y_lo);
        y_hi = std::ceil(y_hi);
    }
    if (x_hi <= x_lo)
        x_hi = x_lo + 1;
    if (y_hi <= y_lo)
        y_hi = y_lo + 1;
    auto px = [&](double x, double y) {
        return cv::Point(plot.x + static_cast<int>((x - x_lo) / (x_hi - x_lo) * plot.width),
                         plot.y + plot.height -
                             static_cast<int>((y - y_lo) / (y_hi - y_lo) * plot.height));
    };
    for (int k = 0; k <= 4; ++k) {
        const double yv =
            log_scale ? y_lo + std::round((y_hi - y_lo) * k / 4.0) : y_lo + (y_hi - y_lo) * k / 4.0;
        const cv::Point p = px(x_lo, yv);
        cv::line(img, {plot.x, p.y}, {plot.x + plot.width, p.y}, cv::Scalar(225, 225, 225), 1);
        cv::putText(img, tick_label(yv, log_scale), {area.x + 5, p.y + 4}, cv::FONT_HERSHEY_SIMPLEX,
                    0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
        const double xv = x_lo + (x_hi - x_lo) * k / 4.0;
        const cv::Point q = px(xv, y_lo);
        cv::putText(img, tick_label(xv, false), {q.x - 12, plot.y + plot.height + 16},
                    cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    }
    cv::putText(img, "step", {plot.x + plot.width / 2 - 12, plot.y + plot.height + 34},
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    int legend_y = plot.y + 14;
    for (const Series& s : series) {
        bool have_prev = false;
        cv::Point prev;
        for (std::size_t i = 0; i < s.y.size(); ++i) {
            if (!std::isfinite(s.y[i])) {
                have_prev = false;
                continue;
            }
            const cv::Point p = px(s.x[i], std::clamp(s.y[i], y_lo, y_hi));
            if (have_prev)
                cv::line(img, prev, p, s.colour, 1, cv::LINE_AA);
            if (s.y.size() < 50)
                cv::circle(img, p, 2, s.colour, cv::FILLED, cv::LINE_AA);
            prev = p;
            have_prev = true;
        }
        cv::line(img, {plot.x + plot.width - 150, legend_y - 4},
                 {plot.x + plot.width - 130, legend_y - 4}, s.colour, 2);
        cv::putText(img, s.label, {plot.x + plot.width - 125, legend_y}, cv::FONT_HERSHEY_SIMPLEX,
                    0.4, s.colour, 1, cv::LINE_AA);
        legend_y += 15;
    }
}

} // namespace

void write_curves_png(const std::string& path, const RunLog& log, const std::string& title) {
    cv::Mat img(460, 1200, CV_8UC3, cv::Scalar(255, 255, 255));
    const char* loss_names[5] = {"L_diff", "L_sdf", "L_eik", "L_surf", "total"};
    std::vector<Series> losses;
    for (int k = 0; k < 5; ++k) {
        Series s{loss_names[k], kColours[k], {}, {}};
        for (const TrainRecord& r : log.train()) {
            s.x.push_back(static_cast<double>(r.step));
            s.y.push_back(r.loss[static_cast<std::size_t>(k)]);
        }
        losses.push_back(std::move(s));
    }
    const double nan = std::numeric_limits<double>::quiet_NaN();
    draw_panel(img, {0, 0, 600, 460}, title + ": training losses (log10)", losses, true, nan, nan);

    std::vector<Series> val;
    std::vector<int> ns;
    for (const ValRecord& r : log.val())
        for (const ValAtN& v : r.per_n)
            if (std::find(ns.begin(), ns.end(), v.n) == ns.end())
                ns.push_back(v.n);
    std::sort(ns.begin(), ns.end());
    std::size_t colour = 0;
    auto add_series = [&](const std::string& label,
                          const std::function<double(const ValRecord&)>& get) {
        Series s{label, kColours[colour++ % 8], {}, {}};
        for (const ValRecord& r : log.val()) {
            s.x.push_back(static_cast<double>(r.step));
            s.y.push_back(get(r));
        }
        val.push_back(std::move(s));
    };
    auto at_n = [](const ValRecord& r, int n) -> const ValAtN* {
        for (const ValAtN& v : r.per_n)
            if (v.n == n)
                return &v;
        return nullptr;
    };
    for (const int n : ns)
        add_series("rot@15 N=" + std::to_string(n), [=](const ValRecord& r) {
            const ValAtN* v = at_n(r, n);
            return v ? v->rotation : nan;
        });
    if (!ns.empty()) {
        const int n = ns.back();
        add_series("trans@0.1 N=" + std::to_string(n), [=](const ValRecord& r) {
            const ValAtN* v = at_n(r, n);
            return v ? v->translation : nan;
        });
    }
    add_series("F@0.05",
               [=](const ValRecord& r) { return r.f_score_05 >= 0 ? r.f_score_05 : nan; });
    draw_panel(img, {600, 0, 600, 460}, "validation (held-out scenes)", val, false, 0.0, 1.0);

    io::Image out(img.cols, img.rows, 3);
    for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) {
            const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
            out.at(x, y, 0) = p[2];
            out.at(x, y, 1) = p[1];
            out.at(x, y, 2) = p[0];
        }
    io::write_png(path, out);
}

} // namespace gcray::train
