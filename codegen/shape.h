#ifndef FV_CODEGEN_SHAPE_H
#define FV_CODEGEN_SHAPE_H

#include <stdarg.h>
#include <stdio.h>

#include "ir.h"

/* Binds input dims, infers every shape and folds constant subgraphs. */
fv_status fv_graph_infer(fv_graph *g, const fv_bind *b, fv_error *err);
/* The unary function a node computes (its kind and alpha/beta). */
fv_activation fv_node_activation(const fv_node *n);

#endif
