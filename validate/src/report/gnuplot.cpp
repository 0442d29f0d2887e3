#include "gnuplot.h"

#include <fcntl.h>
#include <spawn.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "mpdem/engine/error.h"

extern char** environ;

namespace mpdem::validate::report {

namespace fs = std::filesystem;

TemporaryDirectory::TemporaryDirectory() {
  std::string pattern = (fs::temp_directory_path() / "mpdem-report-XXXXXX").string();
  if (!::mkdtemp(pattern.data()))
    throw TaskError("report: cannot create a temporary directory " + pattern + ": " +
                    std::strerror(errno));
  path_ = pattern;
}

TemporaryDirectory::~TemporaryDirectory() {
  std::error_code ec;
  fs::remove_all(path_, ec);  // best effort: a leftover in /tmp is not worth a crash
}

std::string GnuplotQuote(const std::string& text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out + "\"";
}

namespace {

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteFile(const fs::path& path, const std::string& content) {
  std::ofstream out(path, std::ios::binary);
  out << content;
  if (!out) throw TaskError("report: cannot write " + path.string());
}

}  // namespace

Gnuplot::Gnuplot(fs::path work_dir) : work_dir_(std::move(work_dir)) {
  // Probe the terminals once: pngcairo draws anti-aliased text; the libgd png is the fallback.
  for (const char* terminal : {"pngcairo", "png"}) {
    const fs::path probe = work_dir_ / "probe.gp";
    WriteFile(probe, std::string("set terminal ") + terminal + "\n");
    std::string log;
    const int status = Run(probe, &log);
    if (status == 127)
      throw TaskError("report: cannot run gnuplot (install the Debian package gnuplot-nox): " +
                      log);
    if (status == 0) {
      png_terminal_ = terminal;
      return;
    }
  }
  throw TaskError("report: this gnuplot has neither the pngcairo nor the png terminal");
}

fs::path Gnuplot::WriteData(const std::string& name, const std::string& content) const {
  const fs::path path = work_dir_ / name;
  WriteFile(path, content);
  return path;
}

int Gnuplot::Run(const fs::path& script, std::string* log) const {
  const fs::path log_path = script.string() + ".log";
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  // A private HOME keeps a user's ~/.gnuplot out of the plots, and the C locale keeps '.' as
  // the decimal sign: the same inputs give the same files on every machine set-up.
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e) {
    const std::string s = *e;
    if (s.rfind("HOME=", 0) == 0 || s.rfind("LC_", 0) == 0 || s.rfind("LANG=", 0) == 0 ||
        s.rfind("GNUPLOT_", 0) == 0)
      continue;
    env_strings.push_back(s);
  }
  env_strings.push_back("HOME=" + work_dir_.string());
  env_strings.push_back("LC_ALL=C.UTF-8");
  std::vector<char*> envp;
  for (auto& s : env_strings) envp.push_back(s.data());
  envp.push_back(nullptr);
  std::string program = "gnuplot", script_arg = script.string();
  char* argv[] = {program.data(), script_arg.data(), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, "gnuplot", &actions, nullptr, argv, envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    *log = std::string("posix_spawnp(gnuplot): ") + std::strerror(rc);
    return 127;
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR)
      throw TaskError(std::string("report: waitpid(gnuplot): ") + std::strerror(errno));
  *log = ReadFile(log_path);
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

std::vector<fs::path> Gnuplot::Render(const std::string& stem, const std::string& body,
                                      PlotSize size) const {
  const fs::path png = work_dir_ / (stem + ".png"), svg = work_dir_ / (stem + ".svg");
  std::ostringstream script;
  const std::string dims = std::to_string(size.width_px) + "," + std::to_string(size.height_px);
  script << "set encoding utf8\n";
  if (png_terminal_ == "pngcairo")
    script << "set terminal pngcairo enhanced color font 'DejaVu Sans,11' size " << dims << "\n";
  else
    script << "set terminal png enhanced size " << dims << "\n";
  script << "set output " << GnuplotQuote(png.string()) << "\n" << body << "\nunset output\n";
  script << "reset\nset encoding utf8\n";
  script << "set terminal svg enhanced font 'DejaVu Sans,11' size " << dims << "\n";
  script << "set output " << GnuplotQuote(svg.string()) << "\n" << body << "\nunset output\n";
  const fs::path script_path = work_dir_ / (stem + ".gp");
  WriteFile(script_path, script.str());
  std::string log;
  const int status = Run(script_path, &log);
  if (status != 0)
    throw TaskError("report: gnuplot failed on plot '" + stem + "' (exit " +
                    std::to_string(status) + "): " + log);
  for (const fs::path& p : {png, svg}) {
    std::error_code ec;
    if (!fs::exists(p, ec) || fs::file_size(p, ec) == 0)
      throw TaskError("report: gnuplot wrote no " + p.filename().string() + " for plot '" + stem +
                      "': " + log);
  }
  return {png, svg};
}

}  // namespace mpdem::validate::report
