/* board.h: the Cortex-M4 port's hardware interface (STM32F4-like: bxCAN1, SysTick, TIM1). */
#ifndef BOARD_H
#define BOARD_H

void systick_handler(void);
void can1_rx0_handler(void);
void board_safe_output(void);

#endif /* BOARD_H */
