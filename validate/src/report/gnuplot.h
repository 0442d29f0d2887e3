// Drawing with gnuplot (Debian package gnuplot-nox) as a child process: each plot is a
// script plus data files in a private temporary directory; the same script body is rendered
// once to PNG (pngcairo when this gnuplot has it, else the libgd png terminal) and once to
// SVG. The engine knows nothing of this: the files end up in the report's artifact.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace mpdem::validate::report {

// A private temporary directory, removed with its content on destruction.
class TemporaryDirectory {
 public:
  TemporaryDirectory();  // throws TaskError when it cannot be created
  ~TemporaryDirectory();
  TemporaryDirectory(const TemporaryDirectory&) = delete;
  TemporaryDirectory& operator=(const TemporaryDirectory&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Escapes a string for a double-quoted gnuplot string ("...").
std::string GnuplotQuote(const std::string& text);

struct PlotSize {
  int width_px = 1000;
  int height_px = 700;
};

class Gnuplot {
 public:
  // Finds gnuplot (PATH) and which PNG terminal it has. Throws TaskError naming the
  // Debian package when gnuplot is missing or cannot draw PNG.
  explicit Gnuplot(std::filesystem::path work_dir);
  const std::string& png_terminal() const { return png_terminal_; }  // "pngcairo" or "png"

  // Writes a data file into the work directory and returns its absolute path.
  std::filesystem::path WriteData(const std::string& name, const std::string& content) const;

  // Renders `body` (everything after `set terminal` / `set output`) to <stem>.png and
  // <stem>.svg in the work directory and returns the two paths. Throws TaskError with
  // gnuplot's messages when it fails or writes nothing.
  std::vector<std::filesystem::path> Render(const std::string& stem, const std::string& body,
                                            PlotSize size) const;

 private:
  // Runs gnuplot on a script; returns its exit status, its stderr/stdout in *log.
  int Run(const std::filesystem::path& script, std::string* log) const;

  std::filesystem::path work_dir_;
  std::string png_terminal_;
};

}  // namespace mpdem::validate::report
