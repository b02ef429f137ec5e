/* Camera-specific frame layouts that need unpacking before AGC (firmware_cfg/cameras/ names
 * them with [source] frame_layout). Generic capture only calls these. */
#ifndef FTEDGE_FRAME_LAYOUT_H
#define FTEDGE_FRAME_LAYOUT_H

#include <stddef.h>
#include <stdint.h>

/* InfiRay P2 Pro / Topdon TC001: one YUYV buffer of width x height holding two stacked images;
 * the lower half (rows height/2 .. height-1) is the raw thermal data, width x height/2
 * little-endian 16-bit samples carried in the bytes YUYV would use for those rows. */

/* 1 when a YUYV stream of this size can carry the P2 Pro layout (an even height). */
int ft_p2pro_fits(int is_yuyv, int width, int height);

/* The lower half's samples into `out` (width x height/2, row-major, no padding). */
void ft_p2pro_unpack(const uint8_t *yuyv, size_t bytesperline, int width, int height, uint16_t *out);

#endif
