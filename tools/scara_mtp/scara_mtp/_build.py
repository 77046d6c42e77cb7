"""cffi builder of scara_mtp._scara (API mode, out of line).

The extension is compiled against the real C headers (``set_source`` includes them), so every
declaration below is checked by the compiler: a field that is not in the header, or a function
whose prototype differs, fails the build instead of reading wrong memory. Fields written as
``...;`` and arrays as ``[...]`` take their layout and sizes from the headers.

The extension links two C libraries: libscara (lib/: the task reader, planner, simulation)
and libscara_cosim (tools/cosim: the closed-loop replay through the drive cores, which lib/
must not contain). Where they come from, in this order:
  1. ``SCARA_PREFIX``: an installed libscara (``make install PREFIX=...``), headers in
     ``$SCARA_PREFIX/include/scara`` (or ``include``), and either ``lib/libscara.so`` and
     ``lib/libscara_cosim.so`` (linked, their folder the extension's run path) or the static
     ``lib/libscara.a`` and ``lib/libscara_cosim.a`` (linked into the extension, with the
     libraries ``lib/pkgconfig/scara.pc`` names, or NLopt, SUNDIALS and cJSON by name without
     pkg-config).
  2. The repository this file sits in (tools/scara_mtp/scara_mtp/_build.py): its headers and
     ``build/lib/libscara.so`` and ``build/lib/libscara_cosim.so``, which are made first
     (``make build/lib/libscara.so build/lib/libscara_cosim.so``), the extension's run path.

Used by setup.py (``cffi_modules``) for ``pip install``, and by the Makefile as
``python tools/scara_mtp/scara_mtp/_build.py --inplace`` (builds into the package folder).
"""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent
PKG_ROOT = HERE.parent  # tools/scara_mtp
REPO = PKG_ROOT.parent.parent
MODULES = ("lib/core", "lib/vtab", "lib/task", "lib/plan", "lib/sim", "tools/cosim")

CDEF = r"""
#define SCARA_MAX_JOINTS ...
#define SCARA_TASK_NAME_MAX ...
#define SCARA_PLAN_MAX_COEF ...
#define SCARA_PLAN_MAX_SPANS ...
#define SCARA_PLAN_MAX_WARNINGS ...
#define SCARA_VTAB_HEADER_SIZE ...
#define SCARA_PLAN_MAX_SOLVES ...
#define SCARA_PLAN_PATH_SCAN ...
#define SCARA_PLAN_GAP_LEVELS ...

typedef double scara_real_t;

typedef enum {
    SCARA_OK, SCARA_E_ARG, SCARA_E_NONFINITE, SCARA_E_UNREACHABLE, SCARA_E_SINGULAR,
    SCARA_E_CAPACITY, SCARA_E_PATH, SCARA_E_FORMAT, SCARA_E_VERSION, SCARA_E_TRUNCATED,
    SCARA_E_CRC, SCARA_E_RANGE, SCARA_E_IO, SCARA_E_INFEASIBLE, SCARA_E_NOT_CONVERGED,
    SCARA_E_INTERNAL, ...
} scara_status_t;
const char *scara_status_str(scara_status_t status);
const char *scara_version_str(void);

/* lib/core */
typedef enum { SCARA_MODEL_2R, SCARA_MODEL_RRP, ... } scara_model_t;
typedef struct {
    scara_model_t model;
    unsigned n_joints;
    scara_real_t l1, l2;
    ...;
} scara_robot_t;
typedef struct {
    scara_real_t r, l, kt, kb, gear;
} scara_motor_t;
typedef struct {
    scara_real_t u_max[...], i_max[...], di_max[...], i_rms_max[...], qd_max[...];
    scara_real_t q_min[...], q_max[...], qdd_max[...], qddd_max[...];
} scara_limits_t;
typedef enum { SCARA_PATH_SPIRAL, SCARA_PATH_LINE, SCARA_PATH_ARC, SCARA_PATH_SPLINE, ... }
    scara_path_kind_t;
typedef struct {
    scara_path_kind_t kind;
    scara_real_t gamma_f;
    int elbow;
    ...;
} scara_path_t;
void scara_path_eval(const scara_path_t *path, scara_real_t gamma, scara_real_t r[5][3]);
void scara_kin_fk(const scara_robot_t *robot, const scara_real_t q[], scara_real_t r[3]);
typedef struct {
    scara_real_t min_abs_sin_q2;
    scara_real_t gamma_min_sin_q2;
    scara_real_t min_reach, max_reach;
    ...;
} scara_jpath_t;
typedef struct {
    scara_real_t r[5][3];
    scara_real_t q[5][3];
    scara_real_t sin_q2;
} scara_jgeom_t;
scara_status_t scara_jpath_init(scara_jpath_t *jpath, const scara_robot_t *robot,
                                const scara_path_t *path, scara_real_t *fail_gamma);
scara_status_t scara_jpath_eval(const scara_jpath_t *jpath, scara_real_t gamma,
                                scara_jgeom_t *geom);

/* lib/plan */
typedef enum {
    SCARA_LIM_U, SCARA_LIM_I, SCARA_LIM_DI, SCARA_LIM_QD, SCARA_LIM_QDD, SCARA_LIM_QDDD,
    SCARA_LIM_Q, SCARA_LIM_I_RMS, SCARA_LIM_COUNT, ...
} scara_limit_kind_t;
const char *scara_limit_str(scara_limit_kind_t kind);
typedef struct {
    int phase;
    double gamma_f;
    unsigned degree;
    unsigned n_coef;
    double knots[...];
    double coef[...];
    double tf;
    ...;
} scara_profile_t;
typedef struct {
    unsigned iteration;
    unsigned round;
    double tf;
    double worst_violation;
} scara_plan_progress_t;
typedef enum { SCARA_METHOD_AUTO, SCARA_METHOD_THESIS, ... } scara_method_t;
typedef struct {
    scara_method_t method;
    unsigned grid;
    double table_dt;
    unsigned degree;
    unsigned min_power;
    double tf_init;
    double u_headroom;
    double i_headroom;
    unsigned table_version;
    double loop_bandwidth_hz;
    double loop_phase_margin_deg;
    unsigned control_points;
    int control_points_fixed;
    unsigned dense_factor;
    double tolerance;
    unsigned max_eval;
    unsigned max_rounds;
    unsigned adapt_rounds;
    void (*progress)(void *ctx, const scara_plan_progress_t *p);
    void *progress_ctx;
    ...;
} scara_plan_settings_t;
void scara_plan_settings_default(scara_plan_settings_t *settings);
typedef struct {
    scara_robot_t robot;
    scara_motor_t motors[...];
    scara_limits_t limits;
    scara_path_t path;
    scara_plan_settings_t settings;
    ...;
} scara_plan_problem_t;
typedef struct {
    scara_limit_kind_t limit;
    unsigned joint;
    double t0, t1;
} scara_plan_span_t;
typedef struct {
    int nlopt_result;
    unsigned evaluations;
    unsigned round;
    unsigned grid;
    unsigned constraints;
    double tf;
} scara_plan_solve_record_t;
typedef struct {
    scara_status_t status;
    char message[...];
    double fail_gamma;
    scara_profile_t profile;
    unsigned iterations;
    unsigned rounds;
    double wall_s;
    double cpu_s;
    unsigned grid, dense_grid;
    double dense_dt_max;
    double tf_start;
    double max_violation_grid, max_violation_dense;
    double max_violation_hold;
    double peak_di_hold[...];
    scara_limit_kind_t worst_limit;
    unsigned worst_joint;
    double worst_t;
    double peak[8][3];
    double limit[8][3];
    unsigned n_spans;
    scara_plan_span_t spans[...];
    double excess[8][3];
    unsigned newton_steps;
    unsigned refine_steps;
    double tf_refine_in, tf_refine_out;
    unsigned n_solves;
    scara_plan_solve_record_t solves[...];
    unsigned warm_from;
    double warm_tf_from;
    int warm_kept;
    ...;
} scara_plan_result_t;
scara_status_t scara_plan_solve(const scara_plan_problem_t *problem, scara_plan_result_t *res);
typedef struct {
    scara_status_t status;
    double fail_gamma;
    char message[...];
    unsigned n_scan;
    double q_min[3], q_max[3];
    double dq_max[3];
    double first_move[3];
    double min_abs_sin_q2, gamma_min_sin_q2;
    double min_reach, max_reach;
    double t_velocity;
    ...;
} scara_plan_path_info_t;
scara_status_t scara_plan_path_analyse(const scara_plan_problem_t *problem, unsigned n_scan,
                                       scara_jpath_t *jpath, scara_plan_path_info_t *info);
typedef struct {
    scara_status_t status;
    char message[...];
    double fail_gamma;
    double hold_torque[3];
    double hold_current[3];
    double breakaway_torque[3];
    double breakaway_current[3];
    ...;
} scara_plan_static_t;
scara_status_t scara_plan_static_check(const scara_plan_problem_t *problem, const scara_jpath_t *jpath,
                                       const scara_plan_path_info_t *info, scara_plan_static_t *out);
typedef struct {
    scara_status_t status;
    char message[...];
    unsigned k[...];
    double tf[...];
    double wall_s[...];
    int monotone;
    double tf_fit;
    int infimum;
    double tf_inf;
    double p, c;
    double gap;
    ...;
} scara_plan_gap_t;
scara_status_t scara_plan_gap(const scara_plan_problem_t *problem, scara_plan_gap_t *gap);
scara_status_t scara_plan_control_points(const scara_plan_problem_t *problem, unsigned *k, double *loss);
typedef enum {
    SCARA_PLAN_FILE_JSON, SCARA_PLAN_FILE_VTAB, SCARA_PLAN_FILE_TABLE_CSV,
    SCARA_PLAN_FILE_TRAJECTORY_CSV, SCARA_PLAN_N_FILES, ...
} scara_plan_file_index_t;
typedef struct {
    const char *name;
    char *data;
    size_t len;
} scara_plan_file_t;
typedef struct {
    double j;
    double bandwidth_hz;
    double kp, ki, kd, tau_d;
    double phase_margin_deg, gain_margin_db;
    double u_sat;
    double u_hold;
    int safe_hold;
    double q_lsb;
    double q_quantisation;
} scara_plan_loop_t;
typedef struct {
    scara_plan_file_t file[...];
    uint32_t n_samples;
    unsigned table_version;
    scara_plan_loop_t loop[...];
    double quantisation_error[...];
    unsigned n_warnings;
    char warnings[...][200];
    char message[...];
    ...;
} scara_plan_files_t;
scara_status_t scara_plan_render(const char *name, const scara_plan_problem_t *problem,
                                 const scara_plan_result_t *res, scara_plan_files_t *files);
void scara_plan_files_free(scara_plan_files_t *files);
scara_status_t scara_plan_solve_render(const char *name, const scara_plan_problem_t *problem,
                                       scara_plan_result_t *res, scara_plan_files_t *files);

/* lib/task */
typedef struct {
    char name[...];
    scara_plan_problem_t problem;
} scara_task_t;
typedef struct {
    char field[...];
    char reason[...];
} scara_task_error_t;
scara_status_t scara_task_load_file(const char *file, scara_task_t *task, scara_task_error_t *err);
scara_status_t scara_task_parse(const char *json_text, size_t len, scara_task_t *task,
                                scara_task_error_t *err);
int scara_task_error_format(const scara_task_error_t *err, const char *file, char *buf, size_t len);

/* lib/vtab */
typedef struct {
    uint16_t version;
    uint8_t n_joints;
    uint32_t n_samples;
    uint32_t period_ns;
    uint32_t lsb_uv[...];
    uint32_t joint_crc[...];
    int16_t max_abs[...];
    ...;
} scara_vtab_header_t;
scara_status_t scara_vtab_check(const uint8_t *buf, size_t len, scara_vtab_header_t *header);

/* lib/sim */
typedef enum { SCARA_SIM_HOLD_ZOH, SCARA_SIM_HOLD_LINEAR, ... } scara_sim_hold_t;
typedef enum { SCARA_SIM_SETTLE_ZERO, SCARA_SIM_SETTLE_HOLD_LAST, ... } scara_sim_settle_t;
typedef struct {
    const double *volts[...];
    unsigned n_joints;
    uint32_t n_samples;
    double period;
} scara_sim_drive_t;
typedef struct {
    scara_sim_hold_t hold;
    scara_sim_settle_t settle[...];
    double settle_time;
    double rtol, atol_q, atol_qd, atol_i, atol_energy;
    long max_steps;
    double max_step;
    double out_dt;
    const double *extra_times;
    size_t n_extra;
    ...;
} scara_sim_opts_t;
typedef struct {
    double t;
    int phase;
    int boundary;
    double q[3], qd[3], qdd[3];
    double i[3], di[3], di_left[3];
    double u[3], u_left[3];
    double i2_int[3];
    double e_in, e_copper, e_friction, e_contact, e_kin, e_pot, e_ind;
} scara_sim_point_t;
#define SCARA_SIM_PHASE_MOTION ...
#define SCARA_SIM_PHASE_SETTLE ...
typedef int (*scara_sim_observer_t)(const scara_sim_point_t *point, void *user);
typedef struct {
    long steps, rhs_evals, jac_evals, err_test_fails, nonlin_iters, nonlin_conv_fails;
    long restarts;
    long segments;
    double wall_time;
    double sim_time;
} scara_sim_stats_t;
typedef struct {
    scara_sim_stats_t stats;
    scara_sim_point_t start;
    scara_sim_point_t end_motion;
    scara_sim_point_t end_settle;
    int stopped;
    char failed_call[...];
    int cvode_flag;
    char cvode_flag_name[...];
    char message[...];
    double fail_time;
    ...;
} scara_sim_result_t;
void scara_sim_opts_default(scara_sim_opts_t *opts);
scara_status_t scara_sim_run(const scara_robot_t *robot, const scara_motor_t motors[],
                             const scara_real_t q0[], const scara_real_t i0[],
                             const scara_sim_drive_t *drive, const scara_sim_opts_t *opts,
                             scara_sim_observer_t observer, void *user,
                             scara_sim_result_t *result);
void scara_sim_rest_current(const scara_robot_t *robot, const scara_motor_t motors[],
                            const scara_real_t q[], scara_real_t i0[]);
double scara_sim_energy_residual(const scara_sim_point_t *p0, const scara_sim_point_t *p);
typedef struct {
    double inertia, friction, contact, r, l, kt, kb, km;
} scara_sim_perturb_t;
scara_status_t scara_sim_perturb_parse(const char *spec, scara_sim_perturb_t *perturb, char *err,
                                       size_t errlen);
void scara_sim_perturb_apply(const scara_sim_perturb_t *perturb, scara_robot_t *robot,
                             scara_motor_t motors[]);

/* tools/cosim */
#define SCARA_COSIM_DEFAULT_CPR ...
#define SCARA_COSIM_MAX_TICKS ...
typedef struct {
    double saturated_s;
    double error_peak;
    char state[...];
    int running;
    uint16_t fault;
    uint16_t emcy;
    int done;
    uint32_t done_crc;
    int done_crc_ok;
} scara_cosim_joint_t;
typedef struct {
    double e[...];
    uint32_t n_samples;
    uint64_t hold_ticks;
    uint64_t ticks;
    scara_cosim_joint_t joint[...];
    int drives_ok;
    char message[...];
} scara_cosim_report_t;
scara_status_t scara_cosim_run(const uint8_t *table, size_t len, const scara_robot_t *robot,
                               const scara_motor_t plant_motors[], const scara_motor_t drive_motors[],
                               const scara_real_t q0[], const scara_real_t i0[], uint32_t counts_per_rev,
                               const scara_sim_opts_t *opts, scara_sim_observer_t observer, void *user,
                               scara_sim_result_t *result, scara_cosim_report_t *report);

/* tools/scara_mtp/src/scara_py.h */
typedef struct {
    const scara_robot_t *robot;
    const scara_path_t *path;
    int planar;
    double gamma_near;
    size_t n, cap;
    scara_sim_point_t *points;
    double *tip;
    double *dist;
    const double *loop_e;
    double *e;
    int out_of_memory;
} scara_py_collect_t;
int scara_py_sim_observe(const scara_sim_point_t *point, void *user);
void scara_py_collect_free(scara_py_collect_t *c);
void scara_py_vtab_volts(const uint8_t *buf, const scara_vtab_header_t *header, double *volts);
int scara_py_exchange(const char *a, const char *b);
const char *scara_py_perturb_combined(void);

/* planner progress, back into Python (takes the GIL only while it runs) */
extern "Python" void _scara_py_progress(void *ctx, const scara_plan_progress_t *p);
"""

# The compiler checks the declarations above against the headers; make a mismatch an error.
STRICT = ["-Werror=incompatible-pointer-types", "-Werror=implicit-function-declaration",
          "-Werror=int-conversion", "-Werror=discarded-qualifiers"]


STATIC_LIBS = ["nlopt", "sundials_cvode", "sundials_nvecserial", "cjson", "m"]  # without pkg-config
LIBS = ("scara_cosim", "scara")  # in link order: libscara_cosim uses libscara


def _static_libs(libdir: Path) -> list[str]:
    """The -l libraries scara.pc lists besides libscara itself, for a static link."""
    env = {**os.environ, "PKG_CONFIG_PATH": str(libdir / "pkgconfig")}
    try:
        out = subprocess.run(["pkg-config", "--static", "--libs", "scara"], capture_output=True, text=True, env=env, check=True)
    except (OSError, subprocess.CalledProcessError):
        return STATIC_LIBS
    return [t[2:] for t in out.stdout.split() if t.startswith("-l") and t != "-lscara"]


def _locate() -> dict:
    """The extension's compile and link arguments for the C library (building the repository's
    when that is where it comes from)."""
    prefix = os.environ.get("SCARA_PREFIX")
    if prefix:
        p = Path(prefix).resolve()
        incs = [d for d in (p / "include" / "scara", p / "include")
                if (d / "scara_plan.h").is_file() and (d / "scara_cosim.h").is_file()]
        lib = p / "lib"
        if incs and all((lib / f"lib{n}.so").exists() for n in LIBS):
            return {"include_dirs": [str(incs[0])], "libraries": list(LIBS), "library_dirs": [str(lib)],
                    "runtime_library_dirs": [str(lib)]}
        if incs and all((lib / f"lib{n}.a").exists() for n in LIBS):
            return {"include_dirs": [str(incs[0])], "extra_objects": [str(lib / f"lib{n}.a") for n in LIBS],
                    "libraries": _static_libs(lib)}
        raise SystemExit(f"SCARA_PREFIX={prefix}: needs include[/scara]/scara_plan.h and scara_cosim.h, and "
                         "lib/libscara.so and lib/libscara_cosim.so, or lib/libscara.a and lib/libscara_cosim.a "
                         "(what `make install PREFIX=...` installs)")
    if not (REPO / "lib" / "plan" / "scara_plan.h").is_file():
        raise SystemExit("scara_mtp: not inside the scara-mtp repository and SCARA_PREFIX is not set: "
                         "set SCARA_PREFIX to where libscara is installed")
    libdir = REPO / "build" / "lib"
    targets = [f"build/lib/lib{n}.so" for n in LIBS]
    make = ["make", "-s", "-C", str(REPO), "--no-print-directory", *targets]
    if subprocess.run(make, stdout=sys.stderr).returncode != 0 or not all((REPO / t).exists() for t in targets):
        raise SystemExit(f"scara_mtp: `{' '.join(make)}` failed")
    return {"include_dirs": [str(REPO / m) for m in MODULES], "libraries": list(LIBS),
            "library_dirs": [str(libdir)], "runtime_library_dirs": [str(libdir)]}


def make_ffi(absolute_sources: bool = False):
    where = _locate()
    glue = PKG_ROOT / "src" / "scara_py.c"
    ffi = FFI()
    ffi.cdef(CDEF)
    ffi.set_source(
        "scara_mtp._scara",
        '#include "scara_py.h"\n',
        # setuptools refuses absolute source paths (it lists them in the sdist); ffi.compile
        # builds in another folder, so it needs one
        sources=[str(glue) if absolute_sources else os.path.relpath(glue)],
        include_dirs=where.pop("include_dirs") + [str(PKG_ROOT / "src")],
        **where,
        extra_compile_args=["-std=c11", "-O2"] + STRICT,
        py_limited_api=True,  # one file name (_scara.abi3.so) for setuptools and --inplace
    )
    return ffi


ffibuilder = make_ffi() if __name__ != "__main__" else None


def _build_inplace():
    """Compile into a scratch folder and rename the module into the package (atomically, so a
    running process keeps the file it has mapped)."""
    ffi = make_ffi(absolute_sources=True)
    scratch = REPO / "build" / "py"
    scratch.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=scratch) as tmp:
        built = Path(ffi.compile(tmpdir=tmp, verbose=False))
        target = HERE / built.name
        staged = target.with_name(target.name + ".tmp")
        shutil.copyfile(built, staged)
        os.chmod(staged, 0o755)
        os.replace(staged, target)
    for other in HERE.glob("_scara.*so"):  # e.g. setuptools' _scara.abi3.so: one module only
        if other != target:
            other.unlink()
    print(f"built {target.relative_to(REPO)}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--inplace"]:
        raise SystemExit("usage: python _build.py --inplace")
    _build_inplace()
