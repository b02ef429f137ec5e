/* The one box syntax of every input (--init, [tracker] init_box, the control channel's init):
 * "x y w h" or "x,y,w,h" (spaces allowed around the commas), finite numbers. */
#ifndef FTEDGE_BOX_H
#define FTEDGE_BOX_H

#include <stdbool.h>

/* Four finite numbers and nothing after them; false on anything else (box then undefined). */
bool ft_parse_box(const char *s, double box[4]);

#endif
