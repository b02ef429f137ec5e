/* Records frames as they came from the camera to Y4M (mono or mono16), the format the file
 * source reads back and ffmpeg understands. Written to <path>.part, renamed on close. */
#ifndef FTEDGE_RECORDER_H
#define FTEDGE_RECORDER_H

#include <stddef.h>

#include "frame.h"

typedef struct ft_recorder ft_recorder;

/* An earlier recording at path is rotated to path.1 .. path.keep. */
ft_recorder *ft_recorder_open(const char *path, int width, int height, int bits, int fps, int keep,
                              char *err, size_t err_len);
/* Frames of another size or depth than the recording's are an error. */
int ft_recorder_write(ft_recorder *rec, const ft_frame *frame, char *err, size_t err_len);
/* Finishes and renames into place; returns 0 on success. Always frees rec. */
int ft_recorder_close(ft_recorder *rec, char *err, size_t err_len);

#endif
