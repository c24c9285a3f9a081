// The plant FMUs' glue (see plant_glue.h), shared by every plant_<robot>.fmu. Compiled with -std=c++17 -UNDEBUG
// (Debian's Simbody 3.7 layout).
//
// PlantC is the plant C API's opaque handle; its definition below is token-for-token the one in plant_c.cpp
// (C++'s one-definition rule allows identical definitions in several translation units), so this file can
// reach the HybridPlant behind it for the queries the C API does not offer (push, CoM, angular momentum).
#include "plant_glue.h"

#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

#include "hybrid.hpp"

using namespace plant;

struct PlantC {
  std::unique_ptr<HybridPlant> p;
  std::string error;
};

namespace {

std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void copy_error(const std::string& msg, char* err, int err_size) {
  if (err && err_size > 0) {
    std::strncpy(err, msg.c_str(), size_t(err_size) - 1);
    err[err_size - 1] = '\0';
  }
}

// The same patches as plant.robot.terrain_spec for kinds flat, slope, stairs (height 0) and patches.
std::string terrain_records(const PgTerrain& t) {
  std::string s;
  auto patch = [&](double x_min, double x_max, double z0, double k_x, double k_y = 0.0) {
    s += "patch " + num(x_min) + " " + num(x_max) + " " + num(-1e300) + " " + num(1e300) + " " + num(z0) + " " +
         num(k_x) + " " + num(k_y) + " " + num(t.mu) + "\n";
  };
  if (t.kind == 0) {
    patch(-1e300, 1e300, 0.0, 0.0);
  } else if (t.kind == 1) {
    patch(-1e300, 1e300, 0.0, t.k_x, t.k_y);
  } else if (t.kind == 3) {
    for (int i = 0; i < t.n_patches && i < PG_MAX_PATCHES; ++i) {
      const PgPatch& p = t.patch[i];
      s += "patch " + num(p.x_min) + " " + num(p.x_max) + " " + num(p.y_min) + " " + num(p.y_max) + " " +
           num(p.z_0) + " " + num(p.k_x) + " " + num(p.k_y) + " " + num(p.mu) + "\n";
    }
  } else {
    const double sgn = t.direction >= 0 ? 1.0 : -1.0;
    patch(-1e300, t.start_x, 0.0, 0.0);
    for (int i = 0; i < t.count; ++i) {
      const bool last = i == t.count - 1;
      patch(t.start_x + i * t.run, last ? 1e300 : t.start_x + (i + 1) * t.run, 0.0 + sgn * (i + 1) * t.rise, 0.0);
    }
  }
  if (t.fc_time >= 0) s += "friction_change " + num(t.fc_time) + " " + num(t.fc_mu) + " -1\n";
  s += "option rtol " + num(t.rtol) + "\noption atol " + num(t.atol) + "\n";
  s += "option max_num_steps " + std::to_string(t.max_num_steps) + "\n";
  s += "option init_step " + num(t.init_step) + "\n";
  if (t.continue_tol >= 0) s += "option continue_tol " + num(t.continue_tol) + "\n";
  static const char* const kMethods[] = {"adams", "bdf", "erk"};  // the FMU parameter method (plant_fmu.METHODS)
  if (t.method >= 0 && t.method < 3) s += std::string("option method ") + kMethods[t.method] + "\n";
  return s;
}

}  // namespace

extern "C" {

PlantC* pg_create(const char* robot_spec, const PgTerrain* tr, char* err, int err_size) {
  std::ifstream f(robot_spec ? robot_spec : "");
  if (!f) {
    copy_error(std::string("cannot read the robot specification ") + (robot_spec ? robot_spec : "(null)"), err,
               err_size);
    return nullptr;
  }
  std::string spec, line;
  while (std::getline(f, line)) {
    std::istringstream in(line);
    std::string kind;
    in >> kind;
    if (kind == "patch" || kind == "friction_change" || kind == "option") continue;
    spec += line + "\n";
  }
  spec += terrain_records(*tr);
  // The C API reads a file: hand it an anonymous in-memory one (nothing is written to disk).
  const int fd = memfd_create("plant_fmu_spec", MFD_CLOEXEC);
  if (fd < 0) {
    copy_error("memfd_create failed", err, err_size);
    return nullptr;
  }
  size_t done = 0;
  while (done < spec.size()) {
    const ssize_t n = write(fd, spec.data() + done, spec.size() - done);
    if (n <= 0) {
      close(fd);
      copy_error("writing the in-memory specification failed", err, err_size);
      return nullptr;
    }
    done += size_t(n);
  }
  const std::string path = "/proc/self/fd/" + std::to_string(fd);
  PlantC* p = plant_create(path.c_str());
  close(fd);
  if (!p) copy_error(std::string("plant_create: ") + plant_create_error(), err, err_size);
  return p;
}

int pg_push(PlantC* p, double fx, double fy, double fz) {
  try {
    p->p->set_external_force(0, Vector3d(0, 0, 0), Vector3d(fx, fy, fz), Vector3d(0, 0, 0));
    return 0;
  } catch (const std::exception& e) {
    p->error = e.what();
    return -1;
  }
}

int pg_contact_side(const PlantC* p, int i) {
  const std::string& n = p->p->model().spec().contacts.at(size_t(i)).name;
  if (n.rfind("right", 0) == 0) return -1;
  if (n.rfind("left", 0) == 0) return 1;
  return 0;
}

int pg_outputs(PlantC* p, int held, PgOutputs* out) {
  try {
    HybridPlant& h = *p->p;
    Model& md = h.model();
    const int nc = h.num_contacts();
    if (nc > PG_MAX_CONTACTS) throw std::invalid_argument("more contact points than the FMU glue handles");
    const Dynamics d = h.dynamics();
    const VectorXd q = h.q(), u = h.u();
    md.set_state(q, u);
    const Vector3d c = md.com(), cv = md.com_velocity();
    for (int r = 0; r < 3; ++r) { out->com[r] = c[r]; out->com_vel[r] = cv[r]; }
    int first = 0;  // foot of the first point not free (0: flight)
    out->n_contacts = 0;
    out->friction_ratio = 0;
    for (int i = 0; i < nc; ++i) {
      const Mode m = h.contact_states()[i].mode;
      out->mode[i] = int(m);
      const Vector3d fi(d.force[i][0], d.force[i][1], d.force[i][2]);
      out->f_n[i] = fi.dot(d.n[i]);
      out->f_t1[i] = fi.dot(d.t1[i]);
      out->f_t2[i] = fi.dot(d.t2[i]);
      if (m != Mode::Free) {
        out->n_contacts += 1;
        if (first == 0) first = pg_contact_side(p, i);
        if (out->f_n[i] > 0)
          out->friction_ratio = std::max(out->friction_ratio, std::hypot(out->f_t1[i], out->f_t2[i]) / out->f_n[i]);
      }
    }
    // ground points c_i - r_i n_i (the sphere's touch point; the point itself for radius 0)
    md.set_state(q, VectorXd::Zero(md.nu()));
    std::vector<Vector3d> pos(nc);
    for (int i = 0; i < nc; ++i) {
      const ContactSpec& cs = md.spec().contacts[i];
      pos[i] = md.station_position(md.body_index(cs.body, "contact"), Vector3d(cs.pos[0], cs.pos[1], cs.pos[2])) -
               cs.radius * d.n[i];
    }
    auto foot_in_contact = [&](int side) {
      for (int i = 0; i < nc; ++i)
        if (pg_contact_side(p, i) == side && out->mode[i] != int(Mode::Free)) return true;
      return false;
    };
    int st = held;
    if (st == 0 || !foot_in_contact(st)) {
      if (first != 0) {
        st = first;
      } else if (st == 0) {
        int low = -1;
        for (int i = 0; i < nc; ++i)
          if (pg_contact_side(p, i) != 0 && (low < 0 || pos[i][2] < pos[low][2])) low = i;
        if (low < 0) throw std::invalid_argument("no contact point named left... or right... (no feet)");
        st = pg_contact_side(p, low);
      }
    }
    out->stance = st;
    const bool touching = foot_in_contact(st);
    Vector3d sum(0, 0, 0);
    int n = 0;
    for (int i = 0; i < nc; ++i) {
      if (pg_contact_side(p, i) != st || (touching && out->mode[i] == int(Mode::Free))) continue;
      sum += pos[i];
      n += 1;
    }
    const Vector3d ps = sum / double(n);
    md.set_state(q, u);
    const Vector3d L = md.angular_momentum(ps);
    for (int r = 0; r < 3; ++r) {
      out->p_st[r] = ps[r];
      out->com_rel[r] = c[r] - ps[r];
      out->L_st[r] = L[r];
    }
    return 0;
  } catch (const std::exception& e) {
    p->error = e.what();
    return -1;
  }
}

int pg_take_events(PlantC* p, char* buf, int buf_size) {
  HybridPlant& h = *p->p;
  std::string text;
  const int n = int(h.event_log().size());
  for (const Event& e : h.event_log()) {
    text += "t = " + num(e.t) + ": " + e.kind;
    if (e.contact >= 0 && e.contact < h.num_contacts()) text += " " + h.model().spec().contacts[e.contact].name;
    if (!e.detail.empty()) text += " (" + e.detail + ")";
    text += "\n";
  }
  h.clear_event_log();
  copy_error(text, buf, buf_size);
  return n;
}

}  // extern "C"
