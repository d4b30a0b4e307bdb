/* A model ready to run on the host: the prepared graph, its interpreter, and
 * the bindings of its tensors to EXR channels and recurrent state. */
#ifndef FV_HOST_MODEL_H
#define FV_HOST_MODEL_H

#include "array.h"
#include "../codegen/ir.h"
#include "../codegen/lower_s8.h"
#include "../quant/interp.h"
#include "io/exr.h"
#include "../runtime/platform/frame_window.h"

#define FV_MAX_BIND_CHANNELS 16

typedef struct fv_binding {
  int tensor;
  int num_channels;                        /* 0 with attr set: a header float */
  char channels[FV_MAX_BIND_CHANNELS][64];
  char attr[128];
} fv_binding;

typedef struct fv_host_model {
  fv_graph graph;
  fv_interp interp;
  int shaped;    /* the graph stage done (fv_host_model_shape) */
  int prepared;  /* and the interpreter set up on it */
  fv_binding inputs[32], outputs[32];
  int num_inputs, num_outputs;
  /* Frames of any size: the model runs at the frame padded right and bottom up
   * to its size multiple (fv_graph_size_multiple), edge pixels repeated; win.w,
   * win.h are that padded size, win.frame_w, frame_h the frame's.  Frame-sized
   * inputs are gathered into it, frame-sized outputs cropped out of it;
   * recurrent state stays at the padded size.  padded: win differs from the frame. */
  fv_window win;
  int padded;
} fv_host_model;

fv_status fv_host_model_load(fv_host_model *m, const char *path, fv_error *err);
/* Precision of a run: fp32 (the reference), fp32-acc64, fp16, int8, mixed. */
typedef struct fv_run_precision {
  fv_precision_mode mode;
  fv_precision acc;
  const char *qparams;     /* .fvq, needed by int8 and mixed, unless: */
  const fv_graph *ranges_from;  /* the same model prepared alike, with calibrated ranges */
  const fv_storage *choice;     /* mixed: per node */
} fv_run_precision;
int fv_parse_precision(const char *s, fv_run_precision *p);
/* The graph stage of the one compile pipeline (host_tools/pipeline.h), shared
 * by fovea compile and the interpreters: shapes the graph for bind (padded up
 * to the model's size multiple), assigns precision p and, when lower is set,
 * reads the int8 ranges and lowers int8 (lower 0: fovea compile --plan, which
 * plans the graph before lowering and needs no --qparams).  No interpreter.
 * frame: as fv_host_model_prepare_frame. */
fv_status fv_host_model_shape(fv_host_model *m, const fv_bind *bind, const fv_run_precision *p, const char *frame,
                              int lower, fv_error *err);
/* Shapes the graph for a frame size or explicit input shapes, applies the
 * precision (fv_host_model_shape) and sets up the interpreter; recurrent
 * states start at zero. */
fv_status fv_host_model_prepare_as(fv_host_model *m, const fv_bind *bind, const fv_run_precision *p, fv_error *err);
/* The same for the sizes of a frame (path): when the graph cannot take them,
 * the error names the frame first. */
fv_status fv_host_model_prepare_frame(fv_host_model *m, const fv_bind *bind, const fv_run_precision *p, const char *frame,
                                      fv_error *err);
/* Copies each state output into its paired input (after a frame). */
void fv_host_model_carry_state(fv_host_model *m);
void fv_host_model_reset_state(fv_host_model *m);
int fv_host_model_is_state_input(const fv_host_model *m, int tensor);
/* An integer input (a shape, axes, pads, indices: dtype int64 in the graph) made a
 * constant of a's values, which must be integers (read as float32: exact to 2^24),
 * before the model is prepared: it is specialized on them.  Later frames must agree. */
fv_status fv_host_model_bind_integer(fv_host_model *m, int tensor, const fv_array *a, const char *file, fv_error *err);
int fv_host_model_is_state_output(const fv_host_model *m, int tensor);
/* Fills bound inputs from an EXR frame; every bound layer must be present at
 * the model's size. */
fv_status fv_host_model_bind_frame(fv_host_model *m, const char *path, const fv_exr_image *img, fv_error *err);
/* --input NAME=FILE.npy, shared by fovea run and fovea calibrate: reads each
 * float32 .npy (rank <= 4), checks the names against the graph's inputs,
 * prepares m for their shapes with precision p if it is not prepared yet (an
 * error then names frame first, when given), and writes them into the
 * interpreter.  Every non-state input must be given; state inputs not given
 * keep their values (zero after prepare).  Errors name the spec or the file. */
fv_status fv_host_model_bind_inputs(fv_host_model *m, int n, char *const *specs, const fv_run_precision *p,
                                    const char *frame, fv_error *err);
/* Fills the non-state inputs from DIR/<input>.npy; prepares the model for
 * their shapes with precision p first if it is not prepared yet. */
fv_status fv_host_model_bind_npy_frame(fv_host_model *m, const char *dir, const fv_run_precision *p, fv_error *err);
/* Either kind of frame (img NULL: an .npy directory), preparing on the first. */
fv_status fv_host_model_bind_any(fv_host_model *m, const char *path, const fv_exr_image *img, const fv_run_precision *p,
                                 fv_error *err);
/* Writes bound outputs as the channels of one EXR file.  With metadata
 * fovea.output_attrs its header is src's fovea.* float attributes (src, the
 * input frame, may be NULL) and the listed metadata values; else none. */
fv_status fv_host_model_write_frame(fv_host_model *m, const char *path, const fv_exr_image *src, fv_error *err);
/* The model's size multiple per axis ([0] height, [1] width; 1: none) and so its
 * minimum frame: that of the inputs' dims ("height/16", fv_graph_size_multiple)
 * and, where pooling inside needs more than they say (a U-Net), the smallest
 * power of two M at which the graph at path takes a 3M x 3M frame (then it
 * returns 1, and a frame the graph takes as it is is not padded).  g: the graph
 * loaded from path, not yet prepared. */
int fv_host_size_multiple(const char *path, const fv_graph *g, int64_t multiple[2]);  /* 1: probed */
/* Whether tensor t is frame-sized at the padded size (padded in, cropped out). */
int fv_host_model_is_frame_tensor(const fv_host_model *m, int t);
/* Values the caller gives for input t: at the frame's size for a frame tensor. */
int64_t fv_host_model_input_count(const fv_host_model *m, int t);
/* Writes input t from values at the frame's size (gathered into the padded size). */
fv_status fv_host_model_write_input(fv_host_model *m, int t, const float *data, fv_error *err);
/* Tensor t as float32 (a, allocated, the tensor's rank), cropped to the frame
 * for a frame tensor. */
fv_status fv_host_model_read(fv_host_model *m, int t, fv_array *a, fv_error *err);
void fv_host_model_free(fv_host_model *m);

#endif
